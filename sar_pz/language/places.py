"""Finding the knowledge base's places in normalised text: names, aliases, generated variants,
typos, coordinates and directions from a landmark.

Precedence (longest match first at each position): a name or alias exactly; a generated variant
(without "the", "st"/"saint"/"street", possessives, plurals, hyphens and compact spellings); "the
<head>" for a generic head noun that only one place has ("the church" for "St. Mary's church"),
or the distinctive part of a name ("Montana" for "Hotel Montana"); then fuzzy matching of typos
(rapidfuzz, only for words of 5+ letters that are not common words or cue words, same first
letter, similarity >= 85), or one typo off by edit distance (a letter dropped, added, changed or two
swapped; two for 10+ letters; a four-letter word only for a five-letter name), or sounding alike by
a French/Kreyol key (`sound`: "Matisan" for Martissant); a word of the embedding model's English
vocabulary is never a typo of a name ("buyer" is not Boyer). Also: numbered names with "#", "no."
or "-" and lists of numbers ("Delmas 33 and 41"), singular forms, names glued to the word before or
after them ("incarrefour"), and a name's distinctive words in another order or with one word between
("Magloire ave. Ambroise"). Explicit coordinates ("(2, 3)", "row 1, column 4", "cell 2 3") are
(row, col), 0-based. "<k> cells/blocks <direction> of X" shifts X's cell (``north`` is row - 1);
"near / next to / close to / beside / by / across (from) / in front of / facing / opposite X" is
X's cell with lower confidence (after another place it is only that place's reference point).
Street names match in both languages' order ("rue Makaya" = "Makaya street", "avenue X" = "X
avenue", "rte" = "route", "blvd" = "boulevard"), and by their distinctive part ("Freres" for "Route
de Freres"); "the road" / "the street" never stand for a map's one road, a lone generic noun
("airport") is never a fuzzy name; a typo in a numbered name keeps its number ("Snato 15" = Santo
15); a cut-short name of 5+ letters is the one name it begins ("Bolos" = Bolosse); words of a name
may be split by a comma ("Bertin,Titus"). A place said to lie in a town far from its cell ("Champs
de Mars in Dessalines") is another place of that name and gives no mention, nor does a landmark
given with a distance ("12 km east of X"). Cells off the grid give a mention with ``cell=None``
(no fact). Given the spans a place-mention recognizer marked (`find`'s ``recognized``), a word
group the rules did not accept but spelled like a map name (`loose_candidates`) is that place when
it lies at least half inside a marked span (``how="recognized"``).
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from sar_pz.language.index import vocabulary
from sar_pz.language.knowledge import KnowledgeBase
from sar_pz.language.text import normalize

try:  # optional at import time; required by the embedded backend
    from rapidfuzz import fuzz, process
    from rapidfuzz.distance import OSA
except Exception:  # pragma: no cover
    fuzz = process = OSA = None


@dataclass
class Mention:
    start: int
    end: int
    name: str | None          # canonical place name (None for bare coordinates)
    cell: tuple[int, int] | None  # None: off the map (no fact)
    how: str                  # name | variant | partial | fuzzy | coords | direction | near | semantic
    factor: float = 1.0       # confidence multiplier
    anchor_start: int = -1    # start of the landmark itself inside a direction/near phrase


GENERIC_HEADS = {
    "station", "school", "church", "chapel", "cathedral", "library", "mill", "clinic", "hospital", "bridge", "tower",
    "square", "market", "hotel", "airport", "port", "harbour", "harbor", "stadium", "park", "university", "college",
    "prison", "jail", "palace", "museum", "temple", "mosque", "hall", "office", "depot", "factory", "warehouse",
    "plant", "farm", "barn", "mall", "bank", "bakery", "shop", "store", "restaurant", "cafe", "pharmacy", "garage",
    "centre", "center", "building", "house", "street", "road", "avenue", "camp", "shelter", "dam", "lake", "river",
    "beach", "pier", "dock", "terminal", "theatre", "theater", "cinema", "gym", "pool", "court", "courthouse",
    "cemetery", "lighthouse", "monastery", "convent", "seminary", "academy", "embassy", "barracks", "base",
}
COMMON = set("""
the a an and or but of at in on to from by for with near next into onto over under this that these those there here
it its is are was were be been being has have had do does did not no yes all any some many much more most very just
one two three four five six seven eight nine ten first second third new old big small little great grand upper lower
north south east west northern southern eastern western central main general national public city town village
saint st street road avenue side place area spot zone part block cell row column left right top bottom front back
people person someone somebody man woman child children family house home water fire safe help need please police
market square hall office station school church bridge tower park camp center centre building hotel hospital clinic
high ground route access shelter heat smoke rescue victim victims trapped injured dead missing food medicine
around about after before again also always because every everyone everything everywhere few good here how if
inside outside like long make may might must now only other our out own same should since so still such than then
they them their we us you your he she his her him i me my mine what when where which while who why will would can
could get got go going went come came see saw seen said say tell told know known think thought look looked
""".split())
_DETERMINERS = set("""the a an this that these those my our your his her their its at in to from near by of and or
on into inside outside behind beside around old new main big small local nearby central same whole entire""".split())
_COMPOUND = set("""police fire bus train railway rail gas petrol fuel filling service radio tv power pumping subway
metro tube space weather polling coast guard ambulance lifeboat high primary secondary elementary middle boarding
sunday nursing blood food sperm piggy river sand data seed memory snow grammar art dance driving flight""".split())
_SMALL_STOP = set("""the a an and or of at in on to from by for with near into this that there here it is are was
were be s""".split())
_NUM = {"one": 1, "a": 1, "an": 1, "single": 1, "two": 2, "three": 3, "four": 4, "five": 5, "six": 6, "seven": 7,
        "eight": 8, "nine": 9, "ten": 10, "couple of": 2, "a couple of": 2, "few": 2, "a few": 2}
_DIRS = {"north": (-1, 0), "south": (1, 0), "east": (0, 1), "west": (0, -1), "northeast": (-1, 1),
         "northwest": (-1, -1), "southeast": (1, 1), "southwest": (1, -1), "north east": (-1, 1),
         "north west": (-1, -1), "south east": (1, 1), "south west": (1, -1), "above": (-1, 0),
         "below": (1, 0), "left": (0, -1), "right": (0, 1), "up": (-1, 0), "down": (1, 0)}
_DIR_RE = re.compile(
    r"(?:(?P<n>\d{1,3}|one|two|three|four|five|six|seven|eight|nine|ten|a|an|single|a couple of|couple of|a few|few)\s+"
    r"(?:cells?|squares?|blocks?|steps?|spaces?|tiles?|units?|streets?|moves?)\s+)?"
    r"(?P<adv>just|directly|right|immediately|due|straight|exactly)?\s*"
    r"(?:to the\s+|on the\s+)?(?P<d>north ?east|north ?west|south ?east|south ?west|north|south|east|west|above|below|"
    r"left|right)(?:ern)?\s+(?:side\s+)?(?:of|from)\s+(?:the\s+)?$")
_NEAR_RE = re.compile(
    r"(?P<w>right next to|next to|close to|near to|near of|nearby|near|beside|besides|by|adjacent to|opposite|opposite of|"
    r"right across from|across from|across the street from|across the road from|right across|across|facing|in front of|"
    r"right in front of|behind|around|outside|just outside|close by|not far from|alongside|corner of|at the corner of)\s+(?:the\s+)?$")
_NEAR_FACTOR = {"around": 0.9, "outside": 0.9, "just outside": 0.9, "in front of": 0.9}

_COORD_PATTERNS = [
    (re.compile(r"[\(\[\{<]\s*(\d{1,6})\s*[,;/ ]\s*(\d{1,6})\s*[\)\]\}>]"), False),
    (re.compile(r"(?<![a-z0-9])row\s*(?:number\s*|no\s*|#\s*)?(\d{1,6})\s*(?:,|and|/)?\s*(?:col|column|c|colum|collumn)\.?"
                r"\s*(?:number\s*|no\s*|#\s*)?(\d{1,6})(?![0-9])"), False),
    (re.compile(r"(?<![a-z0-9])(?:col|column)\.?\s*(\d{1,6})\s*(?:,|and|/)?\s*row\s*(\d{1,6})(?![0-9])"), True),
    (re.compile(r"(?<![a-z0-9])r\s?(\d{1,6})\s?c\s?(\d{1,6})(?![a-z0-9])"), False),
    (re.compile(r"(?<![a-z0-9])(?:cell|square|tile|position|coordinates?|coords?|grid|location|point)\s*(?:at\s*|of\s*|is\s*)?"
                r"(\d{1,6})\s*[, x/]\s*(\d{1,6})(?![0-9])"), False),
    (re.compile(r"(?<![a-z0-9])(?:at|to|on|in|near)\s+(\d{1,6})\s*,\s*(\d{1,6})(?![0-9]|\.\d)"), False),
]


_LOCATED_IN = re.compile(r"\s*(?:\d{1,3}\s*)?\)?\s*,?\s*(?:in|at|of|on|near|inside)\s+(?:the\s+)?"
                         r"(?:(?:city|town|commune|area|zone|village|region|department) (?:of\s+)?)?")
_KM = re.compile(r"(?:km|kms|kilomet(?:er|re)s?|miles?|mi)\s*$")
_STREET_FIRST = {"rue": ("street", "st"), "avenue": ("avenue", "ave"), "ave": ("avenue",), "route": ("road",),
                 "chemin": ("road",), "impasse": ("alley",), "ruelle": ("alley",), "boulevard": ("boulevard",),
                 "blvd": ("boulevard",)}
_STREET_HEADS = {"street", "road", "avenue"}  # "the road" is any road: never the one street a map has
_STREET_LAST = {"street": ("rue",), "avenue": ("avenue", "ave"), "ave": ("avenue",), "road": ("route",)}


def _variants(name: str) -> set[str]:
    """Generated spellings of one normalised name."""
    base = normalize(name)
    base = re.sub(r"[^\w\s]", " ", base)
    base = " ".join(base.split())
    out = {base}
    if base.startswith("the "):
        out.add(base[4:])
    for v in list(out):
        toks = v.split()
        for i, t in enumerate(toks):
            for a, bs in (("st", ("saint", "street")), ("saint", ("st",)), ("street", ("st",)), ("ste", ("sainte",)),
                          ("sainte", ("ste", "st")), ("ave", ("avenue",)), ("avenue", ("ave",)), ("rd", ("road",)),
                          ("road", ("rd",)), ("mt", ("mount",)), ("mount", ("mt",)), ("and", ("&",)),
                          ("centre", ("center",)), ("center", ("centre",)), ("theatre", ("theater",)),
                          ("harbour", ("harbor",)), ("hopital", ("hospital",)), ("route", ("rte",)), ("rte", ("route",)),
                          ("boulevard", ("blvd", "bd")), ("blvd", ("boulevard",))):
                if t == a:
                    for b in bs:
                        out.add(" ".join(toks[:i] + [b] + toks[i + 1:]))
    for v in list(out):  # French and English street names: "rue Makaya" = "Makaya street", "avenue X" = "X avenue"
        toks = v.split()
        if len(toks) > 1 and toks[0] in _STREET_FIRST:
            for w in _STREET_FIRST[toks[0]]:
                out.add(" ".join(toks[1:] + [w]))
        if len(toks) > 1 and toks[-1] in _STREET_LAST:
            for w in _STREET_LAST[toks[-1]]:
                out.add(" ".join([w] + toks[:-1]))
    for v in list(out):
        toks = v.split()
        # possessives: "st marys church" -> "st mary church"
        for i, t in enumerate(toks):
            if len(t) > 3 and t.endswith("s") and i < len(toks) - 1:
                out.add(" ".join(toks[:i] + [t[:-1]] + toks[i + 1:]))
                out.add(" ".join(toks[:i] + [t[:-1], "s"] + toks[i + 1:]))  # "barclay 's center" as tokenised
        last = toks[-1]
        if len(last) >= 3 and not last.endswith("s"):
            out.add(" ".join(toks[:-1] + [last + "s"]))
        elif len(last) >= 5 and not last.endswith("ss") and not _english(last[:-1], vocabulary()):  # "carrefour feuille"
            out.add(" ".join(toks[:-1] + [last[:-1]]))
        if len(toks) > 1:
            compact = "".join(toks)
            if len(compact) >= 6:
                out.add(compact)
    return {v for v in out if v}


class PlaceMatcher:
    """Every way a knowledge base's places can be named, compiled into one regex, plus fuzzy
    matching and coordinates."""

    def __init__(self, kb: KnowledgeBase, stop_words: set[str] = frozenset()) -> None:
        self.kb = kb
        self.stop = set(COMMON) | set(stop_words)
        self.table: dict[str, tuple[str, int]] = {}  # variant -> (name, quality)
        entries = [(n, n) for n in kb.places] + [(a, n) for a, n in kb.aliases.items()]
        for label, name in entries:  # exact names and aliases first
            v = " ".join(re.sub(r"[^\w\s]", " ", normalize(label)).split())
            if v:
                self.table.setdefault(v, (name, 0))
        for label, name in entries:
            for v in _variants(label):
                self.table.setdefault(v, (name, 1))
        self._partials(entries)
        self.regex = self._compile([v for v, (_, q) in self.table.items() if q <= 1])
        self.regex_partial = self._compile([v for v, (_, q) in self.table.items() if q == 2])
        self._distinctive: list[tuple[list[str], str]] = []  # (a name's distinctive words, the name)
        for label, name in entries:
            words = [w for w in re.sub(r"[^\w\s]", " ", normalize(label)).split()
                     if len(w) >= 4 and not w.isdigit() and w not in self.stop and w not in GENERIC_HEADS
                     and w not in _STREET_FIRST and w not in _STREET_LAST]
            if len(words) >= 2 and len(set(words)) == len(words):
                self._distinctive.append((words, name))
        self._fuzzy_keys = [v for v in self.table if len(v.replace(" ", "")) >= 5
                            and (self.table[v][1] <= 1 or v.startswith("the "))]
        self._loose_keys = [v for v, (n, q) in self.table.items() if q <= 1 and len(v.replace(" ", "")) >= 4
                            and v not in self.stop and v not in GENERIC_HEADS
                            and not (" " not in v and len(normalize(n).split()) > 1)]  # no compact spellings
        self._sound_keys: dict[tuple[str, int], list[tuple[str, str]]] = {}  # (first letter, length) -> keys
        for v in self._fuzzy_keys:
            sk = sound(v)
            if sk and not v.startswith("the "):
                self._sound_keys.setdefault((sk[0], len(sk)), []).append((sk, v))

    @staticmethod
    def _compile(variants: list[str]) -> "re.Pattern[str] | None":
        if not variants:
            return None
        alts = sorted(variants, key=lambda v: (-len(v), v))
        return re.compile(r"(?<![^\W_])(?:" + "|".join(_pattern(v) for v in alts) + r")(?![^\W_])")

    def _partials(self, entries: list[tuple[str, str]]) -> None:
        heads: dict[str, set[str]] = {}
        mods: dict[str, set[str]] = {}
        for label, name in entries:
            toks = re.sub(r"[^\w\s]", " ", normalize(label)).split()
            if toks and toks[0] == "the":
                toks = toks[1:]
            if len(toks) < 2:
                continue
            if toks[0] in _STREET_FIRST and len(toks) >= 3 and toks[1] in ("de", "du", "des", "la", "le"):
                key = " ".join(toks[2:] if toks[2] not in ("la", "l") else toks[3:])
                if len(key) >= 5 and key not in self.stop:  # "route de freres" -> "freres"
                    mods.setdefault(key, set()).add(name)
                continue
            if toks[-1] in GENERIC_HEADS:
                heads.setdefault(toks[-1], set()).add(name)
                rest = toks[:-1]
            elif toks[0] in GENERIC_HEADS:
                heads.setdefault(toks[0], set()).add(name)
                rest = toks[1:]
            else:
                continue
            key = " ".join(rest)
            if rest and len(key) >= 5 and not all(t in self.stop or t in GENERIC_HEADS for t in rest):
                mods.setdefault(key, set()).add(name)
                if rest[-1].endswith("s") and len(rest[-1]) > 3:  # "st marys" -> "st mary"
                    mods.setdefault(" ".join(rest[:-1] + [rest[-1][:-1]]), set()).add(name)
        for head, names in heads.items():
            if len(names) == 1 and head not in self.table and head not in _STREET_HEADS:
                for art in ("the", "that", "this"):
                    self.table.setdefault(f"{art} {head}", (next(iter(names)), 2))
        for key, names in mods.items():
            if len(names) == 1:
                self.table.setdefault(key, (next(iter(names)), 2))

    # -- finding ---------------------------------------------------------------------------
    def find(self, s: str, recognized: list[tuple[int, int]] | None = None) -> list[Mention]:
        """Every place and coordinate mention in normalised text `s`, sorted, non-overlapping.
        `recognized`: spans of `s` a place-mention recognizer marked; a `loose_candidates` word
        group inside one is a mention of the name it is spelled like (``how="recognized"``)."""
        out: list[Mention] = []
        for m in self._coords(s):
            out.append(m)
        taken = [(m.start, m.end) for m in out]
        self._scan(s, self.regex, out, taken)
        out += self._glued(s, taken)
        out += self._scattered(s, taken)
        for m in self._fuzzy(s, taken):
            out.append(m)
            taken.append((m.start, m.end))
        self._scan(s, self.regex_partial, out, taken)
        out += self._number_lists(s, out, taken)
        if recognized:
            out += self._recognized(s, recognized, taken)
        out.sort(key=lambda m: m.start)
        keep = []
        far = max(3, round(0.08 * max(self.kb.rows, self.kb.cols)))
        for i, m in enumerate(out):
            nxt = out[i + 1] if i + 1 < len(out) else None
            between = s[m.end:nxt.start] if nxt is not None else ""
            # "the hospital in Canape Vert", "the marie of Petionville": a bare head noun that locates itself in
            # another place is not a place
            generic = m.how == "partial" or (m.how == "fuzzy" and s[m.start:m.end].startswith("the "))
            if generic and nxt is not None and _LOCATED_IN.fullmatch(between):
                continue
            # "Champs de Mars in Dessalines", "lavale 2 in Jacmel": a place said to lie in a town far from where the
            # map has it is another place of the same name
            if (nxt is not None and m.cell is not None and nxt.cell is not None and m.how != "coords"
                    and _LOCATED_IN.fullmatch(between)
                    and max(abs(m.cell[0] - nxt.cell[0]), abs(m.cell[1] - nxt.cell[1])) > far):
                continue
            keep.append(m)
        return [d for d in (self._directed(s, m) for m in keep) if d is not None]

    def _scan(self, s: str, rx: "re.Pattern[str] | None", out: list[Mention], taken: list[tuple[int, int]]) -> None:
        if rx is None:
            return
        for m in rx.finditer(s):
            a, b = m.start(), m.end()
            if _overlaps(a, b, taken):
                continue
            key = _key(m.group())
            if key not in self.table:
                continue
            name, quality = self.table[key]
            toks = key.split()
            if len(toks) == 1 and toks[0] in GENERIC_HEADS:  # "police station" is not "the station"
                prev = re.search(r"([^\W_]+)\W*$", s[max(0, a - 40):a])
                if prev and prev.group(1) in _COMPOUND:
                    continue
            how = ("name", "variant", "partial")[quality]
            out.append(self._mention(a, b, name, how, (1.0, 1.0, 0.95)[quality], taken))

    def _mention(self, a: int, b: int, name: str, how: str, factor: float, taken: list[tuple[int, int]]) -> Mention:
        """A mention of `name` at s[a:b], its span taken."""
        taken.append((a, b))
        return Mention(a, b, name, tuple(self.kb.places[name]), how, factor)

    def _scattered(self, s: str, taken: list[tuple[int, int]]) -> list[Mention]:
        """A name of two or more distinctive words said in another order, or with a street word or
        particle between them: "Magloire ave. Ambroise" for Magloire Ambroise Avenue, "Titus Bertin"
        for Bertin Titus (not "Titus said Bertin", not "Ambroise and Magloire")."""
        out: list[Mention] = []
        toks = [(m.start(), m.end(), m.group()) for m in re.finditer(r"[^\W_]+", s)]
        where: dict[str, list[int]] = {}
        for i, (_, _, w) in enumerate(toks):
            where.setdefault(w, []).append(i)
        for words, name in self._distinctive:
            if not all(w in where for w in words):
                continue
            for i in where[words[0]]:
                span = [i] + [min(where[w], key=lambda j: abs(j - i)) for w in words[1:]]
                lo, hi = min(span), max(span)
                a, b = toks[lo][0], toks[hi][1]
                gap = {toks[j][2] for j in range(lo, hi + 1)} - set(words)
                if (hi - lo <= len(words) and gap <= _NAME_GAP and not _overlaps(a, b, taken)
                        and not re.search(r"[\n!?;]", s[a:b])):
                    out.append(self._mention(a, b, name, "variant", 0.95, taken))
                    break
        return out

    def _glued(self, s: str, taken: list[tuple[int, int]]) -> list[Mention]:
        """Names glued to the word before or after them: "incarrefour", "pointe a
        raquettecommunity", when neither the glued token nor the name's glued word is an English
        word ("schoolchildren" is not the school, "millstone" not the mill)."""
        out: list[Mention] = []
        vocab = vocabulary()
        for t in re.finditer(r"[a-z]{8,}", s):
            a, b, tok = t.start(), t.end(), t.group()
            if _english(tok, vocab) or tok in self.table or _overlaps(a, b, taken):
                continue
            hit: tuple[int, int, str] | None = None
            for p in _GLUED_BEFORE:
                rest = tok[len(p):]
                if (tok.startswith(p) and len(rest) >= 5 and self.table.get(rest, ("", 9))[1] <= 1
                        and not _english(rest, vocab)):
                    hit = (a + len(p), b, rest)
                    break
            for k in range(5, len(tok) - 1):  # the shortest name first
                if hit is not None or self.regex is None:
                    break
                if _english(tok[:k], vocab) or not (tok[k:] in vocab or tok[k:] in _GLUED_AFTER):
                    continue
                # the regex sees the text end where the name does
                ends = [m for m in self.regex.finditer(s, max(0, a - 60), a + k) if m.end() == a + k]
                key = _key(ends[-1].group()) if ends else ""
                if self.table.get(key, ("", 9))[1] <= 1 and not _overlaps(ends[-1].start(), a, taken):
                    hit = (ends[-1].start(), a + k, key)
            if hit is not None:
                out.append(self._mention(hit[0], hit[1], self.table[hit[2]][0], "variant", 0.95, taken))
        return out

    def _number_lists(self, s: str, found: list[Mention], taken: list[tuple[int, int]]) -> list[Mention]:
        """The other numbers of a list after a numbered name: "Delmas 33 and 41" names Delmas 41
        too, when the map has it."""
        out: list[Mention] = []
        for m in found:
            toks = (m.name or "").split()
            if m.how not in ("name", "variant", "fuzzy") or len(toks) < 2 or not toks[-1].isdigit():
                continue
            base = " ".join(_key(normalize(m.name)).split()[:-1])
            tail = _NUMBER_LIST.match(s, m.end)
            if tail is None:
                continue
            named = {m.name}
            for num in re.finditer(r"\d+", tail.group()):
                a, b = m.end + num.start(), m.end + num.end()
                hit = self.table.get(f"{base} {num.group()}")
                if hit is not None and hit[0] not in named and not _overlaps(a, b, taken):
                    named.add(hit[0])
                    out.append(self._mention(a, b, hit[0], m.how, m.factor, taken))
        return out

    def _coords(self, s: str) -> list[Mention]:
        out: list[Mention] = []
        for rx, swapped in _COORD_PATTERNS:
            for m in rx.finditer(s):
                if _overlaps(m.start(), m.end(), [(o.start, o.end) for o in out]):
                    continue
                a, b = int(m.group(1)), int(m.group(2))
                r, c = (b, a) if swapped else (a, b)
                cell = (r, c) if 0 <= r < self.kb.rows and 0 <= c < self.kb.cols else None
                out.append(Mention(m.start(), m.end(), self.kb.place_at((r, c)) if cell else None, cell, "coords"))
        return out

    def _fuzzy(self, s: str, taken: list[tuple[int, int]]) -> list[Mention]:
        if process is None or not self._fuzzy_keys:
            return []
        toks = [(m.start(), m.end(), m.group()) for m in re.finditer(r"[^\W_]+", s)]
        out: list[Mention] = []
        used: list[tuple[int, int]] = list(taken)
        max_n = max(len(k.split()) for k in self._fuzzy_keys)
        for n in range(min(max_n, 4), 0, -1):
            for i in range(len(toks) - n + 1):
                a, b = toks[i][0], toks[i + n - 1][1]
                if _overlaps(a, b, used):
                    continue
                grams = [t[2] for t in toks[i:i + n]]
                if (grams[0] in _SMALL_STOP and not (grams[0] == "the" and n > 1)) or grams[-1] in _SMALL_STOP:
                    continue
                if n == 1 and (len(grams[0]) < 4 or grams[0] in self.stop or grams[0] in GENERIC_HEADS
                               or grams[0].isdigit()):  # "airport" alone is not "Airport Road"
                    continue
                if any(g.isdigit() for g in grams[:-1]):
                    continue
                text = " ".join(grams)
                if len(text.replace(" ", "")) < 4:
                    continue
                if len(text) == 4:  # four letters: only a five-letter name with one letter dropped ("sano", "mehr")
                    short = [k for k in self._fuzzy_keys if len(k) == 5 and k[0] == text[0] and " " not in k]
                    hit = self._one_typo(text, grams, short)
                elif grams[0] == "the":  # "the chruch" only against "the <head>" forms, by the head
                    if len(grams[1]) < 5 or (grams[1].endswith("s") and grams[1][:-1] in GENERIC_HEADS):
                        continue  # "the hospitals" are not the one hospital
                    cands = [k for k in self._fuzzy_keys if k.startswith("the ") and len(k.split()) == n
                             and k.split()[1][0] == grams[1][0] and abs(len(k) - len(text)) <= 2]
                    hit = process.extractOne(text, cands, scorer=fuzz.ratio, score_cutoff=85) if cands else None
                else:
                    slack = 3 if len(text) >= 12 else 2  # "cois de bouquet" for Croix des Bouquets
                    cands = [k for k in self._fuzzy_keys if k[0] == text[0] and abs(len(k) - len(text)) <= slack
                             and abs(len(k.split()) - n) <= 1 and not k.startswith("the ")]
                    hit = process.extractOne(text, cands, scorer=fuzz.ratio, score_cutoff=85 if len(text) <= 8 else 82)
                    if hit is not None and _other_words(grams, hit[0].split()):
                        hit = None  # "coral" is a word, not Corail; "town has" is no typo of Town Hall
                    if hit is None:
                        hit = self._one_typo(text, grams, cands)
                    if hit is None and n == 1 and not _english(text, vocabulary()):  # cut short: "bolos" for Bolosse
                        pre = [k for k in cands if " " not in k and k.startswith(text) and len(k) - len(text) <= 2]
                        hit = (pre[0], 85.0, 0) if len(pre) == 1 else None
                    if hit is None:
                        hit = self._sounds_like(text, grams)
                if hit is None or hit[0] == text:
                    continue
                if grams[-1].isdigit() and hit[0].split()[-1] != grams[-1]:  # "snato 15" is Santo 15, not Santo 17
                    continue
                out.append(self._mention(a, b, self.table[hit[0]][0], "fuzzy", 0.9 * hit[1] / 100.0, used))
        return out

    def loose_candidates(self, s: str, taken: list[tuple[int, int]]) -> list[tuple[int, int, str, float]]:
        """(start, end, key, similarity) of the word groups of `s` (1-4 words, outside `taken`)
        that are spelled like a name or variant of the map (rapidfuzz ratio >= `LOOSE_CUTOFF`,
        `LOOSE_OTHER_LETTER` with another first letter, even when they are English words; no
        compact spelling of a name of several words) and that the matcher's
        rules did not accept: the places a recognizer may confirm ("chand mase" for Champ de Mars).
        Best first; none overlapping."""
        if process is None or not self._loose_keys:
            return []
        toks = [(m.start(), m.end(), m.group()) for m in re.finditer(r"[^\W_]+", s)]
        cands: list[tuple[float, int, int, int, str]] = []
        for n in range(4, 0, -1):
            for i in range(len(toks) - n + 1):
                a, b = toks[i][0], toks[i + n - 1][1]
                grams = [t[2] for t in toks[i:i + n]]
                text = " ".join(grams)
                if (_overlaps(a, b, taken) or grams[0] in _SMALL_STOP or grams[-1] in _SMALL_STOP or len(text) < 4
                        or (n == 1 and (grams[0] in self.stop or grams[0] in GENERIC_HEADS or grams[0].isdigit()))
                        or any(g.isdigit() for g in grams[:-1]) or re.search(r"[\n!?;.]", s[a:b])):
                    continue
                keys = [k for k in self._loose_keys if abs(len(k) - len(text)) <= max(2, len(text) // 3)
                        and abs(len(k.split()) - n) <= 1]
                cutoff = LOOSE_CUTOFF + (5 if len(text) <= 5 else 0)
                hit = process.extractOne(text, keys, scorer=fuzz.ratio, score_cutoff=cutoff) if keys else None
                if hit is None or (grams[-1].isdigit() and hit[0].split()[-1] != grams[-1]):
                    continue
                if hit[0][0] != text[0] and hit[1] < LOOSE_OTHER_LETTER:
                    continue
                cands.append((-hit[1], -(b - a), a, b, hit[0]))
        out: list[tuple[int, int, str, float]] = []
        for neg, _, a, b, key in sorted(cands):
            if not _overlaps(a, b, [(x, y) for x, y, _, _ in out]):
                out.append((a, b, key, -neg))
        return out

    def _recognized(self, s: str, recognized: list[tuple[int, int]], taken: list[tuple[int, int]]) -> list[Mention]:
        """The `loose_candidates` at least half inside a recognized span: mentions of their names."""
        out = []
        for a, b, key, score in self.loose_candidates(s, taken):
            inside = max((min(b, y) - max(a, x) for x, y in recognized), default=0)
            if inside * 2 >= b - a and not _overlaps(a, b, taken):
                out.append(self._mention(a, b, self.table[key][0], "recognized", 0.9 * score / 100.0, taken))
        return out

    def _sounds_like(self, text: str, grams: list[str]) -> tuple[str, float, int] | None:
        """The one name `text` sounds like, by `sound` keys of 5+ letters with the same first letter
        that are equal (one typo apart for keys of 7+ letters, two for 10+): Kreyol and phonetic
        spellings ("matisan" for Martissant, "leyogann" for Leogane), when no word of `text` is an
        English word, an inflection of one, or a word of one or two letters."""
        vocab = vocabulary()
        key = sound(text)
        if len(key) < 5 or any(len(g) <= 2 or _english(g, vocab) for g in grams):  # a short key sounds like too much
            return None
        limit = 0 if len(key) < 7 else 1 if len(key) < 10 else 2
        names = {self.table[k][0]: k for n in range(len(key) - limit, len(key) + limit + 1)
                 for sk, k in self._sound_keys.get((key[0], n), ())
                 if OSA.distance(key, sk, score_cutoff=limit) <= limit}
        if len(names) != 1:  # none, or sounding like two names: no guess
            return None
        k = next(iter(names.values()))
        return k, 85.0, 0

    def _one_typo(self, text: str, grams: list[str], cands: list[str]) -> tuple[str, float, int] | None:
        """The one name `text` misses by a single typo (a letter dropped, added, changed, or two
        swapped; two typos when `text` has 10+ characters), when the changed words are no English words or
        inflections of one ("jacmul", "gaboyn" are typos; "buyer" and "borers" are words, not
        Boyer): fuzz.ratio counts a swap or a changed letter as two edits, which rejects them in
        short names."""
        vocab = vocabulary()
        limit = 1 if len(text) < 10 else 2
        best: dict[str, tuple[int, str]] = {}  # name -> (fewest typos, the first key that close)
        if any(len(g) <= 2 for g in grams):  # "de ma" is not Delma(s): a space made a letter is one edit
            return None
        for k in cands:
            d = OSA.distance(text, k, score_cutoff=limit)
            if d > limit or any(_english(g, vocab) and g not in k.split() for g in grams):
                continue
            name = self.table[k][0]
            if name not in best or d < best[name][0]:
                best[name] = (d, k)
        if len(best) != 1:  # none, or two names within reach: no guess
            return None
        d, key = next(iter(best.values()))
        return key, 100.0 * (1.0 - d / max(len(text), len(key))), 0

    def _directed(self, s: str, m: Mention) -> Mention | None:
        if m.how == "coords":
            return m
        before = s[max(0, m.start - 60):m.start]
        d = _DIR_RE.search(before)
        if d and _KM.search(before[:d.start()]):  # "12 km east of X": X is only a reference point, far off
            return None
        if d:
            k = d.group("n")
            k = int(k) if k and k.isdigit() else _NUM.get(k or "one", 1)
            dr, dc = _DIRS[" ".join(d.group("d").split()) if " " in d.group("d") else d.group("d")]
            r, c = m.cell[0] + k * dr, m.cell[1] + k * dc
            cell = (r, c) if 0 <= r < self.kb.rows and 0 <= c < self.kb.cols else None
            start = m.start - (len(before) - d.start())
            return Mention(start, m.end, self.kb.place_at(cell) if cell else None, cell, "direction",
                           0.9 * m.factor, anchor_start=m.start)
        n = _NEAR_RE.search(before)
        if n:
            start = m.start - (len(before) - n.start())
            w = " ".join(n.group("w").split())
            return Mention(start, m.end, m.name, m.cell, "near", _NEAR_FACTOR.get(w, 0.8) * m.factor,
                           anchor_start=m.start)
        return m


LOOSE_CUTOFF = 80.0
"""The rapidfuzz ratio a recognized place mention needs to a map name (85 for 5 letters or fewer)."""
LOOSE_OTHER_LETTER = 90.0
"""... and when its first letter is not the name's."""
_WORD_GAP = r"(?:\.?\s+|,\s*)"
_NUMBER_GAP = r"(?:\s*#\s*|-|\.?\s+(?:no|nr|number|num)\s*\.?\s*#?\s*|\.?\s+|,\s*)"  # "delmas #33", "santo-15"
_NUMBER_SEP = re.compile(r"\s*#\s*|-|\s+(?:no|nr|number|num)\s*\.?\s*#?\s*(?=\d+$)")


_GLUED_BEFORE = ("in", "at", "to", "from", "on", "near")
_GLUED_AFTER = {"is", "in", "at", "to", "of", "we", "on", "my", "us"}
_NAME_GAP = {"ave", "avenue", "st", "street", "rue", "rd", "road", "route", "rte", "blvd", "boulevard", "zone",
             "area", "de", "du", "des", "la", "le", "of"}  # what may stand between a name's words
_NUMBER_LIST = re.compile(  # a list ends the place phrase: "delmas 33 and 41, ..." not "and 2 children", "and 2 of"
    r"(?:\s*(?:,|&|/|and|or)\s*(?:#\s*)?\d{1,3}(?![\w]))+"
    r"(?=\s*(?:$|[.,;:!?)\n-]|(?:and|or|near|street|road|avenue|area|zone|district|please)(?![\w])))")


def _pattern(variant: str) -> str:
    """The regex of one spelling: words apart by spaces (a full stop or comma allowed), a final
    number also by '#', '-' or 'no.'."""
    toks = variant.split()
    if len(toks) > 1 and toks[-1].isdigit():
        return _WORD_GAP.join(map(re.escape, toks[:-1])) + _NUMBER_GAP + re.escape(toks[-1])
    return _WORD_GAP.join(map(re.escape, toks))


def _key(matched: str) -> str:
    """The table key of a regex match: "Delmas No. 33" -> "delmas 33"."""
    return " ".join(_NUMBER_SEP.sub(" ", matched).replace(".", " ").replace(",", " ").split())


_SOUNDS = [(re.compile(a), b) for a, b in (
    (r"eaux?|aux?", "o"), (r"oi", "wa"), (r"qu|ck|c(?![eiyh])", "k"), (r"c(?=[eiy])", "s"), (r"ph", "f"),
    (r"gn", "ny"), (r"y", "i"), (r"(?<![cs])h", ""), (r"([a-z])\1+", r"\1"), (r"(?<=[aeiou])r(?![aeiou])", ""),
    (r"(?<=[a-z]{3})(?:es|e|s|t|d|x)\b", ""))]


def sound(text: str) -> str:
    """A rough key of how a French or Kreyol place name sounds: hard c and qu are k, eau and au
    are o, oi is wa, y is i; double letters, a silent h, an r after a vowel and silent final
    letters dropped ("Martissant" and "Matisan" both give "matisan")."""
    for rx, repl in _SOUNDS:
        text = rx.sub(repl, text)
    return text


_INFLECTIONS = ("s", "es", "d", "ed", "ing", "er", "ers", "ly")  # and "ies" for "y"


def _english(word: str, vocab: frozenset[str]) -> bool:
    """`word` is an English word or an inflection of one ("quakes", "borers", "diets")."""
    if word in vocab or (word.endswith("ies") and word[:-3] + "y" in vocab):  # "bakeries"
        return True
    for suffix in _INFLECTIONS:
        stem = word[:-len(suffix)]
        if word.endswith(suffix) and len(stem) >= 3 and (stem in vocab or stem + "e" in vocab):
            return True
    return False


def _other_words(grams: list[str], name: list[str]) -> bool:
    """Some word of `grams` is an English word that is not the name's word in its place, nor one
    typo from it ("has" for "hall" is another word; "bouquet" for "bouquets" is a typo)."""
    vocab = vocabulary()
    if len(grams) == 1:
        return grams[0] not in name and _english(grams[0], vocab)
    if len(grams) != len(name):
        return False
    return any(g != w and _english(g, vocab) and OSA.distance(g, w, score_cutoff=1) > 1 for g, w in zip(grams, name))


def _overlaps(a: int, b: int, spans: list[tuple[int, int]]) -> bool:
    return any(a < y and x < b for x, y in spans)
