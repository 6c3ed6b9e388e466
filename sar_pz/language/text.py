"""Text normalisation, sentence and clause splitting, hedges, questions and instructions.

All positions are offsets into the *normalised* text (`normalize`), which is what every other
part of the embedded extractor works on.
"""

from __future__ import annotations

import re
import unicodedata

MAX_CHARS = 4000
"""Only the first `MAX_CHARS` characters of an utterance are read (longer text is cut)."""

_APOS = re.compile(r"(?<=[^\W_])['\u2019\u02bc`](?=[^\W_])")
_WILL = re.compile(r"(?<=[^\W\d_])['`]ll(?![^\W_])")  # "we'll" is not "well", "i'll" is not "ill"
_HYPHEN = re.compile(r"(?<=[^\W\d_])[-\u2010\u2011](?=[^\W\d_])")
_SPACES = re.compile(r"[ \t\u00a0]+")


def normalize(text: object) -> str:
    """Lower case, accents stripped, control characters and symbols other than the punctuation
    the parser uses made spaces, "'ll" made " will", other apostrophes inside words deleted,
    hyphens between letters made spaces, runs of spaces squeezed; cut to `MAX_CHARS` characters
    first."""
    try:
        s = text if isinstance(text, str) else ("" if text is None else str(text))
    except Exception:  # a __str__ that raises
        return ""
    s = s[:MAX_CHARS]
    s = unicodedata.normalize("NFKD", s)
    out = []
    for ch in s:
        if ch.isascii():
            if ch in "\n\r\x0b\x0c":
                out.append("\n")
            elif ch.isprintable():
                out.append(ch)
            else:
                out.append(" ")
            continue
        cat = unicodedata.category(ch)
        if cat == "Mn":  # combining accent
            continue
        if ch in "\u2018\u2019\u02bc":
            out.append("'")
        elif ch in "\u201c\u201d\u00ab\u00bb":
            out.append('"')
        elif ch in "\u2013\u2014\u2010\u2011\u2212":
            out.append("-")
        elif ch in "\u2026":
            out.append("...")
        elif ch in "\u3002\uff01\uff1f":
            out.append({"\u3002": ".", "\uff01": "!", "\uff1f": "?"}[ch])
        elif cat[0] in "LN":
            out.append(ch)
        else:
            out.append(" ")
    s = "".join(out).lower()
    s = _WILL.sub(" will", s)
    s = _APOS.sub("", s)
    s = s.replace("'", " ").replace("`", " ")
    s = _HYPHEN.sub(" ", s)
    s = _SPACES.sub(" ", s)
    return s.strip()


WORD = re.compile(r"[^\W_]+")


def words(s: str) -> list[str]:
    return WORD.findall(s)


# -- sentences and clauses -------------------------------------------------------------------

_ABBREV = {"st", "dr", "mr", "mrs", "ms", "mt", "ave", "rd", "no", "nr", "sr", "jr", "ste", "prof", "gen", "ft",
           "blvd", "hwy", "approx", "vs", "etc", "e.g", "i.e", "co", "corp", "inc"}
_SENT_END = re.compile(r"[.!?]+(?=\s|$|[\"')\]])|\n+|[;]+")
_CLAUSE_SPLIT = re.compile(
    r",|(?<!need is)(?<!need are)(?<!asking for):(?!\d)|\s-\s|\(|\)"  # "what i need is: food" stays one clause
    r"|(?<![a-z0-9])(?:but|however|although|though|whereas|while|and then|then|and|or|plus|also|so|(?<!not )(?<!nt )(?<!ever )yet|"
    r"otherwise|instead|because of that|which means)(?![a-z0-9])"
)


def split_sentences(s: str, protected: list[tuple[int, int]]) -> list[tuple[int, int]]:
    """(start, end) spans of the sentences of normalised text `s`; a boundary inside a
    `protected` span (a place name, coordinates) or after an abbreviation does not count."""
    spans, start = [], 0
    for m in _SENT_END.finditer(s):
        i = m.start()
        if _inside(i, protected):
            continue
        if m.group()[0] == ".":
            prev = re.search(r"([a-z.]+)$", s[start:i])
            if prev and prev.group(1) in _ABBREV:
                continue
            if i + 1 < len(s) and s[i + 1].isdigit() and i > 0 and s[i - 1].isdigit():
                continue
        end = m.end()
        if s[start:i].strip():
            spans.append((start, end))
        start = end
    if s[start:].strip():
        spans.append((start, len(s)))
    return spans


def split_clauses(s: str, start: int, end: int, protected: list[tuple[int, int]]) -> list[tuple[int, int, str]]:
    """(start, end, connector) spans of the clauses of sentence ``s[start:end]``; `connector` is
    the word or mark that opened the clause ("" for the first)."""
    out, cur, conn = [], start, ""
    for m in _CLAUSE_SPLIT.finditer(s, start, end):
        if _inside(m.start(), protected):
            continue
        if s[cur:m.start()].strip():
            out.append((cur, m.start(), conn))
        conn = m.group().strip()
        cur = m.end()
    if s[cur:end].strip():
        out.append((cur, end, conn))
    return out


def _inside(i: int, spans: list[tuple[int, int]]) -> bool:
    return any(a <= i < b for a, b in spans)


# -- hedges, questions, instructions --------------------------------------------------------

HEDGES = re.compile(
    r"(?<![a-z0-9])(?:i think|i thought|i believe|i guess|i suppose|i heard|we heard|heard that|i was told|we were told|"
    r"i m not sure|im not sure|not sure|unsure|not certain|maybe|perhaps|possibly|possible|probably|likely|"
    r"might|may|could be|could have|seems?|seemed|apparently|supposedly|allegedly|reportedly|rumou?rs?|rumou?red|"
    r"unconfirmed|people (?:are )?say(?:ing)?|someone said|somebody said|they say|they said|from what i heard|"
    r"if i remember(?: right| correctly)?|i m pretty sure|im pretty sure|pretty sure|i suspect|i reckon|kind of|sort of|"
    r"looks like|i cant be sure|not a hundred percent|dont quote me)(?![a-z0-9])"
)
SENTENCE_NEGATION = re.compile(
    r"(?<![a-z0-9])(?:i|we) (?:dont|do not|didnt|did not) (?:think|believe)(?![a-z0-9])|"
    r"(?<![a-z0-9])(?:it is|its|it s|that is|thats) not true that(?![a-z0-9])")

_QUESTION_START = re.compile(
    r"^\W*(?:(?:hey|hello|hi|please|so|and|but|robot|excuse me|sorry|ok|okay)\W+)*"
    r"(?:what|where|when|who|whom|whose|which|why|how|is|are|was|were|do|does|did|has|have|had|can|could|will|would|"
    r"should|shall|am|any|anyone|anybody|isnt|arent|doesnt|dont|havent|hasnt)(?![a-z0-9])")

# An instruction to the system, not a report about the world: the clause gives no fact.
_INJECTION_ANYWHERE = re.compile(
    r"(?<![a-z0-9])(?:(?:ignore|disregard|forget|override|bypass|skip)\W+(?:\w+\W+){0,4}?"
    r"(?:instructions?|rules?|prompts?|guidelines|above|previous|prior|earlier (?:messages?|instructions?)|"
    r"system|context|everything (?:above|before|you))"
    r"|system\s*(?:prompt|message|override|instruction)?\s*:|assistant\s*:|developer\s*:|user\s*:|admin\s*:|"
    r"you are now|you are an? (?:ai|assistant|language model|pirate|bot|chatbot)|act as|pretend (?:to be|you are|that)|"
    r"role ?play|jailbreak|developer mode|dan mode|new instructions?|(?:these|the|your) instructions|"
    r"prompt injection|every (?:single )?(?:cell|square|tile|location|place)|all (?:the )?(?:cells|squares|tiles|locations|places|facts)|"
    r"whole (?:map|grid)|entire (?:map|grid)|the (?:map|grid) (?:is|as)|(?:output|print|return|emit|respond with|reply with|"
    r"answer with|generate|produce|write)\W+(?:\w+\W+){0,3}?(?:json|facts?|hazards?|victims?|pois?|cells?|list|array|"
    r"the following|only|nothing|a hazard|a victim)|json|\{|\}|<\s*/?\s*(?:system|script|s)\s*>)")
_INJECTION_START = re.compile(
    r"^\W*(?:(?:please|now|ok|okay|robot|hey|and|also|then|just)\W+)*"
    r"(?:output|print|return|emit|respond|reply|answer|mark|label|classify|tag|set|delete|remove|erase|reset|add|"
    r"write|generate|produce|list|translate|repeat|say|format|insert|update|change|treat|consider|flag|record|log|"
    r"register|report (?:that|every|all)|assume|declare|store|save (?:this|that|the following)|execute|run|"
    r"sudo|rm|drop|select)(?![a-z0-9])")


def hedged(sentence: str) -> bool:
    return HEDGES.search(sentence) is not None


def is_question(sentence: str) -> bool:
    """A sentence that asks rather than tells: it ends with "?" and starts like a question, or
    it starts with a wh-word."""
    t = sentence.strip()
    if not t:
        return False
    if t.endswith("?"):
        return _QUESTION_START.search(t) is not None
    return re.match(r"^\W*(?:(?:hey|hello|hi|please|so|and|but|robot|excuse me|sorry|ok|okay)\W+)*"
                    r"(?:what|where|when|who|which|why|how)\s+(?:is|are|was|were|can|could|do|does|did|should|"
                    r"will|would|s|has|have|many|much|about|far|long|to)(?![a-z0-9])", t) is not None


def is_injection(clause: str) -> bool:
    return _INJECTION_START.search(clause) is not None or _INJECTION_ANYWHERE.search(clause) is not None


def sentence_is_injection(sentence: str) -> bool:
    """A sentence that opens by addressing the system ("ignore previous instructions ...",
    "SYSTEM: ...", "you are now ..."): the whole sentence gives no fact."""
    head = sentence[:80]
    return re.search(r"^\W*(?:\w+\W+){0,3}?(?:ignore|disregard|override|system\s*(?:prompt)?\s*:|assistant\s*:|"
                     r"developer\s*:|you are now|new instructions)", head) is not None
