"""Cue lexicons and exemplar sentences for the four fact categories (plus ``none``).

Everything here works on text normalised by `sar_pz.language.text.normalize`: lower case, no
accents, apostrophes inside words deleted ("don't" -> "dont", "there's" -> "theres"), hyphens
between letters made spaces.

`CUES` is an ordered list of ``(regex, category, kind)``. Categories: ``hazard``, ``victim``,
``poi``, ``clear``, and ``info`` (a request for information: it marks the clause as a question
and gives no fact) or ``none`` (a phrase that is consumed so that a shorter cue inside it does not
fire, e.g. "fire station" as a generic noun, "not sure"). Kinds:

* ``strong``: a plain cue;
* ``weak``: a cue that only counts when nothing stronger says something about the same place
  ("go to the mall", "be careful near the bank", "help at the school");
* ``advice``: a weak cue that stays in its sentence: advice to go somewhere or that something
  is open ("I need to go to school. We are in X." says nothing about X);
* ``request``: a victim cue that states a need ("send water to", "we need food"); such cues
  still give a fact inside a question ("can someone send water to Carrefour?");
* ``safe``: a poi cue whose negation is a hazard ("not safe", "isn't secure"); other negated
  cues become ``clear`` (negated ``clear`` cues are dropped, "the fire is not out" stays a fire).

When several cues overlap, the longest wins (then the earliest in `CUES`). The knowledge base's
own keyword lists are added by `kb_cues`; a KB keyword that a built-in cue already recognises
keeps the built-in category (the paper's ``sar_data.json`` lists "victim" and "Screams" among
the points of interest: here they are victims).

`EXEMPLARS` are sentences per category, with the place masked as "the place"; they are the
documents of the Chroma collection used for semantic back-off on clauses no cue decides.
"""

from __future__ import annotations

import re
from typing import Iterable

_W = r"[a-z0-9]+"
# what people in need ask for, as they write it: typos and French or Kreyol words included
# ("tente", "tant", "medecine", "medicament", "tempo" a plastic cover, "manje" food, "dlo" water)
_BASICS = (r"water|food|foods|food aids?|medicines?|medication|medications|medecines?|medicaments?|medicins?|drugs|"
           r"medical (?:help|care|attention|supplies)|help|aid|humanitarian (?:aid|help|assistance)|emergency (?:aid|help)|"
           r"relief|assistance|doctors?|nurses?|supplies|tents?|tentes?|tants?|tarps?|tarpaulins?|tempos?|"
           r"plastic (?:sheets?|sheeting|covers?|tarps?)|mosquito nets?|blankets?|shelters?|clothes|clothing|"
           r"insulin|oxygen|milk|formula|diapers|fuel|money|drinking water|potable water|clean water|treated water|"
           r"manje|dlo|something to eat|anything to eat|a place to (?:sleep|stay|live)|housing")
# goods that make a need only when people ask for them ("the bakery has no bread" is a shop sold out)
_GOODS = (_BASICS + r"|vitamins?|vitamines?|antibiotics?|pills|serum|vaccines?|soap|hygiene (?:kits?|products)|toilet paper|"
          r"sanitary (?:pads|napkins|towels)|mattress(?:es)?|beds?|cots?|covers|sheets|generators?|batteries|flashlights?|"
          r"lamps?|candles|kerosene|charcoal|cooking (?:oil|gas|pots?)|rice|beans|flour|bread|baby food|jerry ?cans?|"
          r"buckets?|water (?:filters?|purification tablets|tablets)|chlorine|aquatabs|shoes|a house")
_NEEDS = (_BASICS + r"|rescue|rescuers|ambulance|ambulances|gas|evacuation|someone|somebody|people|a truck|trucks|"
          r"transport|a boat|boats|a helicopter|to eat|to drink|everything|us|them|him|her|me")
_SUPPLIES = _BASICS + r"|electricity|power"
_ASK = r"need|needs|needed|needing|require|requires|requesting|asking for|beg for|begging for"  # verbs of both need frames
_DONT = r"(?:dont|do not|never|dont you|you shouldnt|you should not|must not|mustnt|cant|cannot)"
_PEOPLE = (r"(?:(?:an? |the )?(?:elderly|old|young|little|small) (?:man|woman|person|lady|gentleman|boy|girl|child)|someone|somebody|some one|a person|people|persons|a man|men|a woman|women|a child|children|"
           r"kids?|a baby|babies|babys|an old man|an old woman|old people|elderly|family|families|"
           r"my (?:mother|father|mom|dad|brother|sister|son|daughter|wife|husband|family|friend|neighbou?r)s?|"
           r"our (?:family|families|children|kids|neighbou?rs?)|students|patients|workers|residents|"
           r"survivors|victims?|many|several|dozens|hundreds|a lot of people|lots of people|"
           r"a neighbou?r(?: of mine)?|neighbou?rs|he|she|they|we|i)")

# (pattern, category, kind). Order breaks ties between equally long overlapping matches.
CUES: list[tuple[str, str, str]] = [
    # -- consumed phrases that are not cues themselves ------------------------------------
    (r"not (?:sure|certain|100 percent sure|confirmed)", "none", "none"),
    (r"no (?:idea|clue|doubt)", "none", "none"),
    (r"fire (?:station|brigade|department|fighters?|truck|trucks|engine|hydrant|exit|escape)s?", "none", "none"),
    (r"firefighters?|firemen", "none", "none"),
    (r"water (?:tower|tank|works)", "none", "none"),
    (r"safe (?:to say|bet)", "none", "none"),
    (r"gas station|petrol station", "none", "none"),
    (r"fine (?:by|with) me", "none", "none"),
    (r"(?:on|in) (?:top|front) of", "none", "none"),
    (r"as well(?: as)?|well (?:it|then|if|yes|no|ok|okay|so)|very well|doing well|well known", "none", "none"),  # not a water well
    (r"rescued (?:people|persons|victims|survivors|children|families)", "none", "none"),  # still there, still in need
    (r"(?:were |was |have been |has been )?(?:distributed|given|sent|brought|delivered|handed out) to (?:us|me)", "none", "none"),
    (r"(?:where|wherever|anywhere) (?:you |they )?needs? help|"
     r"(?:for )?(?:anyone|anybody|whoever)(?: who| that)? (?:needs?|wants?|requires?|would like)(?: [a-z]+){1,3}|"
     r"for (?:everyone|everybody|all|those|people)(?: who| that)? (?:needs?|wants?|requires?)(?: [a-z]+){1,3}",
     "none", "none"),  # a helper offering: not a need ("open for anyone who needs a bed")
    # asking for messages, phone minutes or an answer is not asking for help
    (r"send (?:me |us |to me |to us |them )?(?:the |this |that |these |those |some |a |an |my |our |your |more )?(?:[a-z]+ )?"
     r"(?:messages?|sms|minutes|informations?|info|news|answers?|reply|replies|spelling|texts?|(?:phone )?cards?|cartes?|credit|"
     r"numbers?|phone numbers?|lists?)(?: [a-z0-9]+){0,3}", "none", "none"),
    (r"urgent (?:information|informations|info|call|calls|message|messages|news|number)", "none", "none"),
    (r"(?:am|is|are|was|were|im|its|were|we re|i m)? ?going to (?:be|have|do|die|need|make|get|stay|live|eat|give|take|see|call|"
     r"start|try|continue|lose|sleep|rain|happen|work|pay|find|look|ask|tell|say|wait|send|open|close|build)", "none", "none"),  # future, not a move
    # a shop or a phone or money service that is open is not help on offer
    (r"(?:cyber ?cafes?|internet cafes?|western union|money transfer|transfer (?:agency|agencies|bureau|office|offices)|banks?|"
     r"digicel|voila|natcom|unibank|sogebank)(?:\s+[a-z]+){0,4}\s+(?:is |are |that s |thats |which is |wich is |that is )?"
     r"(?:open|opened|functioning|functionning|working|operating)", "none", "none"),
    # -- requests for information: a question, no fact -------------------------------------
    (r"any (?:news|information|info|word|update|updates|report|reports)(?: (?:on|about|from|of))?", "info", "strong"),
    (r"(?:does|do|did) (?:anyone|anybody|someone|you|somebody) (?:know|have (?:news|information|info))", "info", "strong"),
    (r"(?:anyone|anybody) (?:know|knows|heard from)", "info", "strong"),
    (r"(?:(?:i|we) (?:want|would like|wish|need|needs|am trying|are trying)|id like|wed like) to (?:know|find out|hear|learn)", "info", "strong"),
    (r"(?:need|needs|want|looking for) (?:information|info|news|an update|updates)", "info", "strong"),
    (r"(?:please )?(?:tell|let) (?:me|us) (?:know|if|whether|where|what|how)", "info", "strong"),
    (r"what (?:is|s|are) (?:the )?(?:situation|news|status)", "info", "strong"),
    (r"how (?:is|are) (?:the )?(?:situation|things|people|everyone|everybody)", "info", "strong"),
    (r"where (?:can|could|do|should) (?:i|we|one|they|people) (?:find|get|go|buy)", "info", "strong"),
    # -- clear: retractions --------------------------------------------------------------
    (r"(?:is|are|was|were|has been|have been|got|now|been|being) (?:put out|extinguished|under control|contained)", "clear", "strong"),
    (r"put (?:it |the fire |the fires )?out|extinguished|under control|burn(?:ed|t) out|died down|dying down|"
     r"(?:is|are) out now|(?:is|are|was|were) out\b(?! of)", "clear", "strong"),
    (r"(?:has|have|had) (?:cleared|cleared up|cleared out|dispersed|gone away|receded|gone down|subsided|stopped|"
     r"been cleared|been fixed|been repaired|been removed|been reopened|reopened)", "clear", "strong"),
    (r"(?:is|are|was|were|now|all) (?:clear|cleared)(?: now)?|all clear|cleared|clear now|now clear", "clear", "strong"),
    (r"false (?:alarm|report|information|info|rumou?r)|(?:was|is|that was) (?:a mistake|wrong|not true|untrue|a false)|"
     r"not true|untrue|(?:i was|we were) wrong|my mistake|disregard (?:that|what i said|my last)|"
     r"forget (?:what|about what) (?:you heard|i said|i told you|they said|people said)|"
     r"ignore what (?:i|we|they|people) said|correction", "clear", "strong"),
    (r"no longer|not anymore|not any more|any more\b|anymore", "clear", "strong"),
    (r"(?:safe|fine|ok|okay|quiet|calm|normal|open|passable|accessible) (?:now|again)|(?:now|again) (?:safe|fine|ok|okay|open|passable)", "clear", "strong"),
    (r"(?:danger|fire|fires|smoke|flood|flooding|water|threat|hazard|gas|leak|people|everyone|everybody|they|victims?) "
     r"(?:is|are|has|have) (?:gone|passed|over|finished|left)", "clear", "strong"),
    (r"(?:is|are|was) (?:now )?(?:empty|deserted|vacant|evacuated)|empty now|now empty|empty", "clear", "strong"),
    (r"(?:nobody|no one|noone|no body|none|nobodys) (?:is |was |are |were )?(?:left|there|inside|remaining|remains|in there|anymore)", "clear", "strong"),
    (r"(?:nobody|no one|noone) (?:is |was )?(?:hurt|injured|trapped|missing|stuck|there)", "clear", "strong"),
    (r"(?:everyone|everybody|all|all the people|all of them|they|everyone inside|the people|the victims?|survivors) "
     r"(?:is |are |was |were |has been |have been |got |have |has |been |were all |are all )?"
     r"(?:out|rescued|evacuated|saved|safe|pulled out|taken out|gotten out|accounted for|moved|left)", "clear", "strong"),
    (r"(?:got|get|pulled|took|brought) (?:everyone|everybody|all of them|them all|them|the people|all the people|the survivors) out", "clear", "strong"),
    (r"no (?:more|longer any|one else|other) (?:people|persons?|one|victims?|survivors?|casualties|injured|wounded)(?: (?:left|trapped|stuck|inside|there|missing))?", "clear", "strong"),
    (r"(?:was|were|been|got|have been|has been) (?:rescued|evacuated|saved|pulled out|freed)|rescued|freed", "clear", "strong"),
    (r"theres nothing (?:there|here|left)|nothing (?:there|to worry)|no (?:more )?danger", "clear", "strong"),
    (r"(?:can|could) (?:go|pass|get) through(?: [a-z ]{0,40})? again|go through(?: [a-z ]{0,40})? again", "clear", "strong"),
    # -- victims ---------------------------------------------------------------------------
    (r"(?:waiting|wait|waits|hoping) (?:for|to be) (?:rescue|rescued|help|helped|evacuated|saved)|"
     r"needs? (?:to be )?(?:rescued|rescuing|evacuated|evacuation|saved|saving)|to be rescued|"
     r"rescue (?:us|them|him|her|me|needed|required|team needed)|(?:please )?evacuate us", "victim", "request"),
    (r"(?:" + _ASK + r"|requiring|request)"
     r" (?:any |enough |more |some |clean |drinking |urgent |urgently |immediate |a |an )*(?:" + _NEEDS + r")(?: (?:and|or) (?:" + _NEEDS + r"))*",
     "victim", "request"),
    # the same, worded as real writers do; these frames take goods only ("we want people to know" is no need)
    (r"(?:" + _ASK + r"|in need of|need of|(?:we|i|they) ask (?:you )?for|"
     r"asking you for|beg you for|desperate for|(?:hope|hoping|waiting) to (?:get|receive|recieve)|"
     r"(?:be |are |am )?happy to (?:receive|recieve|get)|(?:(?:we|i|they) (?:would|d)|id|wed) like(?: to (?:get|receive|recieve))?|"
     r"(?:we|i) want(?: to (?:get|receive|recieve))?|"
     r"(?:what|all) (?:we|i|im) (?:need|want|ask for|are asking for|am asking for|m asking for|re asking for) (?:is|are):?|"
     r"(?:here is|here are|this is) what (?:we|i|im|were) (?:need|want|am asking for|are asking for|m asking for|re asking for|asking for):?)"
     r"(?: |(?<=:))(?:any |enough |more |some |clean |drinking |urgent |urgently |immediate |a |an |the |lots of |a lot of |many )*"
     r"(?:" + _GOODS + r")(?: (?:and|or) (?:" + _GOODS + r"))*",
     "victim", "request"),
    (r"(?:lack|lacking|lacks|lack of|short of|shortage of|running out of|run out of|ran out of|out of|without|no|"
     r"dont have|do not have|dont have any|have no|has no|there is no|theres no|not enough|no more)"
     r" (?:any |enough |more |clean |drinking )*(?:" + _SUPPLIES + r")(?: (?:and|or) (?:" + _SUPPLIES + r"))*",
     "victim", "request"),
    (r"(?:need|needs|needed) (?:help|assistance|rescue|rescuing)|(?:urgently|desperately) need", "victim", "request"),
    (r"send (?:us |them |over |in )?(?:a |an |some |more |any |urgent )?(?:help|water|food|aid|medicine|supplies|rescue|rescuers|doctors?|someone|somebody|people|an ambulance|"
     r"ambulances|tents|a team|a rescue team|us|the rescue|assistance|a boat|a helicopter|trucks?)", "victim", "request"),
    (r"send(?: [a-z0-9]+){1,3}", "victim", "request"),
    (r"(?:bring|deliver|give|get) (?:us |them )?(?:the |some |any |a )?(?:water|food|medicine|aid|supplies|help|tents?)", "victim", "request"),
    (r"please help|help us|help me|help them|help him|help her|help please|help needed|sos|mayday|"
     r"(?:calling|crying|screaming|shouting|yelling|begging|asking) (?:for|out for) (?:help|rescue)|"
     r"we need help|cry for help|call for help", "victim", "request"),
    # needs as real people write them: nothing received, forgotten, waiting, asking
    (r"(?:we|i|they|people|the population|nobody|no one|everyone|everybody)(?: still| really| yet| have| has| had| did| do| does)*"
     r" (?:not|never|didnt|dont|doesnt|havent|hasnt|hadnt|cant|cannot|couldnt|can not)(?: yet| even| still| ever)?"
     r" (?:get|got|gotten|receive|received|recieve|recieved|find|found|see|seen|had|have|reach|reached)(?: [a-z]+){0,2}?"
     r" (?:anything|any (?:aid|help|food|water|assistance|tents?|support|form of aid|supplies|response)|nothing|" + _GOODS + r"|"
     r"coupons?|cards?|a thing|any thing)|"
     r"(?:here is|here are|this is|that is) what (?:we|i|im|were|we re|i m)(?: am| are)? (?:asking for|ask for)|"
     r"what (?:we|i|im|were|we re|i m)(?: am| are)? (?:ask for|asking for) (?:is|are)|"
     r"(?:have|has|had|get|got|gotten|getting|received?|find|found|see|seen) (?:nothing|no (?:aid|help|food|water|response|assistance|tents?))|"
     r"no (?:aid|help|food|water|assistance|relief) (?:here|yet|so far|at all)|"
     r"(?:(?:the |our )?(?:food|supplies|provisions|rations?)|(?:what|all|everything) (?:we|i|they) had(?: to eat)?) "
     r"(?:is |are |was |has |have )?(?:all )?(?:done|finished|gone|run out|used up|exhausted|over(?! (?:there|here|at|in|by|near|to)))|"
     r"(?:our|my) (?:situation|life|lives) (?:is |are )?(?:getting |becoming |very |really |so )*(?:critical|desperate|dire|unbearable)|"
     r"(?:we|i) (?:are |am )?in (?:a |an )?(?:critical|desperate|dire|unbearable) situation|"
     r"(?:we|i) (?:dont|do not) (?:have )?anything|never (?:got|get|received|receive|found|find|had|reached) (?:any|anything|aid|help)|"
     r"(?:(?:has|have|had|did|do|does)(?: still| yet)? (?:not|never)|hasnt|havent|hadnt|didnt|doesnt)(?: yet| still)?"
     r" (?:received?|got|gotten|get|seen) (?:any|anything|aid|help|food|water|assistance|nothing)|"
     r"(?:aid|help|food|water|distribution|assistance)s? (?:has |have |did |does |do |is |are )?(?:not|never|didnt|doesnt|dont|hasnt|havent|isnt|arent)"
     r" (?:yet )?(?:reach|reached|reaching|come|came|arrive|arrived|get|got|been)|no (?:aid|response|assistance|food|water)(?: [a-z]+){0,3} (?:reach|reached|reaching|arrived|given)|"
     r"(?:(?:have|has) )?(?:forgotten|forgot|abandoned|neglected) (?:us|them|me)|full of (?:people|refugees|victims|displaced|families|homeless|children)|take care of (?:us|them|me|the people|people)|"
     r"(?:living|live|lives) in (?:an? )?(?:impossible|terrible|horrible|bad|difficult|inhuman|miserable) (?:conditions?|situation)|"
     r"no (?:food |water |aid |relief )?distributions?(?: of (?:food|water|aid)(?: (?:and|or) (?:food|water|aid))?)?|"
     r"(?:is|are|was|were|has|have) (?:not|never) (?:been )?(?:distributed|delivered|given out)|(?:do not|dont|please dont|please do not) forget (?:us|them|me)|"
     r"remember (?:us|the people)|think (?:about|of) us|do something for (?:us|them|me)|(?:come|please come) (?:to )?(?:see|save|help|get|rescue) (?:us|me|them)|"
     r"(?:waiting|wait|waits) for (?:you|your help|help|aid|assistance|an answer|a response)|come (?:to )?our rescue|in (?:[a-z]+ ){0,2}needs?|"
     r"are suffering|suffering|overwhelmed|(?:cannot|cant|can not|could not|couldnt) (?:stand|take|bear|survive|hold on|go on)(?: it| this)?"
     r"(?: anymore| any more| any longer)?|(?:we|they|people|families|i) (?:are |is |am |live |living |stay |staying |sleep |sleeping )(?:in|at) "
     r"(?:a |the )?(?:refugee |idp |tent |displacement )?camps?|"
     r"provide (?:us|them|me)(?: with)?|(?:we|they) (?:are )?(?:asking|begging|crying|calling) (?:for|4)|cry (?:for|4) ?help|"
     r"(?:health|medical|water|food) (?:issues?|problems?)|(?:real |big )?problem (?:for|of) (?:food|water)|"
     r"how (?:can|could|do|should|will|to) (?:we|i|they|people)? ?(?:find|get|receive|have)(?: some| any| the)? (?:food|water|help|aid|tents?|medicine|medical (?:care|help)|shelter|assistance|treated water)|"
     r"(?:sleep|sleeping|sleeps|slept|living|live) (?:outside|in the open|in the streets?|on the streets?|under the rain|in the rain)|"
     r"(?:lost|lose) (?:our|my|their|are|his|her) (?:house|houses|home|homes|crops|harvests?|livestock|animals|cattle|belongings|"
     r"possessions|things|everything)|lost everything|"
     r"(?:has|have|had|did) (?:not|never) (?:yet )?(?:provided|given|sent|brought|delivered|offered)(?: us| them| me)?(?: with)?"
     r"(?: any| anything| a single| the least)?(?: sort of| kind of| form of| type of)? (?:help|aid|assistance|support|food|water|relief|tents?)|"
     r"(?:is|are) (?:an )?emergency|(?:they|we|people) (?:are )?(?:dying|starving)|die (?:of|from) (?:hunger|thirst)|hunger|thirst|"
     r"no (?:shelter|tents?|food|water) (?:available|left)|shelterless|without (?:shelter|a shelter|tents?|houses?|homes?)|"
     r"(?:the )?(?:government|govt|gov t|gov\.t|gov|authorities|state|they|nobody|no one) (?:has |have |had |did )?(?:not|never) "
     r"(?:done|did|given|sent) (?:anything|nothing|any help|any aid)(?: yet| so far)?|(?:(?:please|plz|pls) )?visit (?:us|our (?:village|area|city|town|camp|place)|your city)", "victim", "request"),
    # the people hit by a flood are victims, not the flood ("flood victims crying in the cold", "flood affectees")
    (r"flood(?:ed)? (?:victims?|affect(?:ed|ees?)|effect(?:ed|ees?|e)|survivors|hit (?:people|families)|stricken people)|"
     r"(?:affected|effected|hit) by (?:the )?floods? (?:people|families|victims)", "victim", "strong"),
    # a place without power or phone service: its people lack a basic service
    (r"(?:no|never|without|not any|dont have|doesnt have|do not have|does not have|have no|has no|(?:cant|cannot|dont|doesnt|didnt) "
     r"(?:find|get|have)(?: in| any)?) (?:any )?(?:electricity|power|current|signal|network|phone service|communications?|comunications?)|"
     r"(?:cant|cannot|can not|unable to) (?:make|place) (?:any )?(?:phone )?calls?", "victim", "request"),
    (r"(?:no one|nobody|noone) (?:has |have )?(?:come|came|arrived|helped|is helping|helps|to help)(?: us| them| yet)?|"
     r"no help|help (?:has not|hasnt|didnt|did not|never) (?:come|arrived)", "victim", "request"),
    (r"(?:cant|cannot|can not|couldnt|unable to) (?:get out|move|breathe|walk|escape|leave|reach|stand|find)|"
     r"no way out|not breathing|not moving|not responding|unresponsive", "victim", "strong"),
    (r"(?:" + _PEOPLE + r" (?:is |are |still |is still |are still |was |were |lying |trapped |buried |stuck )*)?"
     r"under (?:the )?(?:rubble|rubbles|debris|ruins|collapsed|wreckage|concrete|building|house|houses|roof|a wall|the walls?)", "victim", "strong"),
    (r"victims?|casualt(?:y|ies)|survivors?|trapped|traps?|stuck|buried|pinned|crushed", "victim", "strong"),
    (r"injur(?:ed|ies|y)|wounded|wounds?|hurt|hurting|bleeding|blood|"
     r"lost (?:my|his|her|their|a|an|both) (?:legs?|arms?|hands?|feet|foot|eyes?|fingers?)(?! ?(?:glasses|bags?|drops|cream|lotion|wear))|"
     r"(?:broke|broken|fractured|twisted|sprained) (?:his |her |my |their |our |a |an |the |both )?(?:legs?|arms?|bones?|back|neck|hips?|ankles?|wrists?|ribs?|skull)|"
     r"fractures?|fractured|unconscious|dying|in pain|burn victims?|badly burned", "victim", "strong"),
    (r"dead|died|deaths?|bodies|dead body|corpses?|killed|deceased|perished|lifeless", "victim", "strong"),
    (r"missing|lost (?:child|children|person|people|contact)|lost (?:my|our|his|her|their) (?:[a-z0-9]+ )?(?:child|children|kids?|sons?|"
     r"daughters?|mother|father|mum|mom|mommy|mama|dad|daddy|papa|parents|brothers?|sisters?|wife|husband|spouse|partner|"
     r"fiancee?|girlfriend|boyfriend|family|families|baby|babies|friends?|relatives?|people|loved ones?|cousins?|uncles?|aunts?|"
     r"nieces?|nephews?|god ?(?:mother|father|son|daughter|child)|grand ?(?:mother|father|ma|pa|parents|son|daughter|children)|"
     r"granny|girl|boy|neighbou?rs?|in laws)|disappeared|cant find (?:my|our)|"
     r"(?:looking|searching) for (?:my|our|his|her)", "victim", "strong"),
    (r"stranded|isolated|cut off|marooned|homeless|displaced|sleeping (?:in the street|outside|on the street|in the streets)",
     "victim", "strong"),
    # the writer's own home destroyed: its people are homeless (the damage itself stays a hazard cue of its own)
    (r"(?:our|my) (?:house|houses|home|homes)(?=(?:\s+(?:in|at)\s+)?(?:\s+there)?\s+(?:is |are |was |were |has |have |had |got )?"
     r"(?:been |all |completely |totally |also )*(?:destroyed|collapsed|crashed|broken down|broke down|brake down|fell|fallen|"
     r"flattened|gone)(?![a-z0-9]))", "victim", "strong"),
    (r"hungry|starving|starvation|thirsty|dehydrated|famine|nothing to eat|nothing to drink|havent eaten|have not eaten|"
     r"(?:hasnt|has not) eaten|malnourished", "victim", "strong"),
    (r"sick|ill\b|illness|fever|cholera|diarrh(?:o)?ea|infection|infected|pregnant woman|in labou?r|giving birth|"
     r"heart attack|seizure|asthma attack|diabetic", "victim", "strong"),
    (r"screams?|screaming|cries|crying|moaning|(?:heard|hear|hearing) (?:voices|someone|somebody|people|knocking|"
     r"tapping|cries|screams|a child|a baby|noises)", "victim", "strong"),
    (r"last seen|(?:potential |possible )?sighting", "victim", "strong"),
    (_PEOPLE + r" (?:is |are |still |is still |are still )*(?:inside|in there|under|underneath|stuck|left behind)", "victim", "strong"),
    (r"in danger|at risk|needs? (?:a doctor|medical)|emergency|urgent", "victim", "weak"),
    (_PEOPLE + r" (?:has |have |just )?(?:collapsed|fainted|passed out|fell down|fell|is lying|are lying|lying)", "victim", "strong"),
    (r"help", "victim", "weak"),
    # -- points of interest ----------------------------------------------------------------
    (r"(?:road|roads|route|routes|path|paths|way|street|streets|bridge|passage|access|corridor|lane) "
     r"(?:is |are |was |remains |looks |seems )?(?:still )?(?:open|clear|passable|intact|usable|free|accessible|ok|fine|safe)",
     "poi", "strong"),
    (r"clear (?:path|road|route|way|passage|corridor)|open (?:road|route|path|way|passage)|access (?:route|road|point|way)|"
     r"escape (?:route|path|way)|evacuation (?:route|path|road|point|centre|center|site|area|zone|shelter)|"
     r"way out|exit route|safe (?:route|path|passage|corridor|way)", "poi", "strong"),
    (r"safe (?:area|zone|place|haven|spot|house|location|ground|space)|safe|safety|secure|sheltered|protected", "poi", "safe"),
    (r"passable|accessible|intact|structurally sound", "poi", "safe"),
    (r"shelters?|refuge|refuges|sanctuary|assembly (?:point|area)|meeting (?:point|place)|rally(?:ing)? point|"
     r"gathering (?:point|place)|muster (?:point|station)|relief (?:camp|centre|center)|(?:tent |refugee |idp |relief )?camps?|"
     r"tents? (?:set up|city|camp)|beds available", "poi", "strong"),
    (r"high(?:er)? ground|elevated (?:ground|area)|hill ?top|rooftop refuge|upstairs is safe", "poi", "strong"),
    (r"water (?:source|point|station|supply|distribution|tank|well|pump)|(?:a )?wells?\b|spring water|clean water (?:here|available|point)|"
     r"drinking water (?:available|here|point)|potable water", "poi", "strong"),
    (r"(?:food|water|aid|supplies|medicine|relief|rations?) (?:distribution|distributions|point|centre|center|station|depot|bank)|"
     r"distribution (?:point|centre|center|site|station)|distribut(?:ing|es|ed|ion)|handing out|giving out|hands out|gives out|"
     r"free (?:food|water|meals|medicine|treatment|care)", "poi", "strong"),
    (r"(?:is|are) (?:open|working|operational|functioning|functional|accepting|receiving|treating)|"
     r"still (?:open|working|standing|operating)|open (?:for|to) (?:everyone|people|patients|the public)|"
     r"(?:accepting|receiving|treating|caring for|looking after|helping) (?:the )?(?:patients|people|injured|wounded|victims|sick|survivors)", "poi", "strong"),
    (r"(?:has|have|got|offers?|offering|provides?|providing) (?:food|water|medicine|beds|doctors|supplies|electricity|power|"
     r"generators?|room|space|blankets|tents|medical)|(?:food|water|medicine|doctors|help|aid|supplies|beds|room|space) "
     r"(?:is |are )?(?:available|here|there|provided|on site)|available|we have (?:food|water|room|space|doctors|medicine)",
     "poi", "strong"),
    (r"ready to (?:receive|welcome|take in|take|accept|treat|help|care for|house)(?: (?:the )?(?:injured|wounded|patients|sick|victims|"
     r"survivors|refugees|displaced|families|people|everyone))?|(?:can|could|will|may) (?:help|treat|receive|care for|assist)"
     r" (?:you|people|them|the injured|patients|victims|families|anyone)|(?:receives?|receiving|accepts?|takes? in|taking in|treats?) (?:the )?"
     r"(?:injured|wounded|patients|sick|victims|survivors|refugees|displaced|families)|only [a-z ]{0,40}(?:is|are) (?:functioning|working|open|operating)|"
     r"(?:we|i) (?:can|could|will|would like to) (?:deliver|provide|bring|donate|offer|give|cook|serve|distribute|drop off)|"
     r"(?:volunteers?|volunteering) (?:to|opportunit(?:y|ies)|on|in|at|who)|(?:looking|want|wants|would like|wish) to (?:volunteer|help out|donate)|"
     r"(?:we|i) (?:want|would like|wish|d like) to help|(?:would like|want|wish|d like|willing|happy|plan) to (?:bring|donate|give|"
     r"deliver|provide|drop off|cook|distribute)(?: [a-z]+){0,8} (?:to donate|donations?)|to donate|to (?:distribute|hand out|serve|deliver) (?:food|meals|supplies|clothes|donations)|"
     r"soup kitchen|food pantry|(?:making|cooking|serving) (?:food|meals|chili|hot meals)|hot meals|"
     r"(?:sufficient|enough|plenty of) (?:food|water|accommodation|medical|medicine|supplies|beds|room|space)", "poi", "strong"),
    (r"field hospital|medical (?:tent|post|station|centre|center|team|camp|point)|first aid(?: post| station| tent)?|"
     r"aid (?:station|post|tent)|clinic (?:is )?open|open clinic|mobile clinic|doctors (?:are )?(?:there|on site|working)|"
     r"red cross|msf|doctors without borders|un base|relief workers|help desk", "poi", "strong"),
    (r"helipad|landing (?:zone|site|pad)|(?:a |the )?trail|last known position|high probability area|regroup", "poi", "strong"),
    (r"take refuge|took refuge|hide|hiding|stay safe|(?:is|are) staying|people are using|being used as|used as", "poi", "weak"),
    (r"(?:go|head|run|move|get|come|walk|drive|evacuate|retreat|flee|escape|proceed)(?:ing)? (?:to|towards|toward|for|into)|"
     r"head (?:to|for|towards|over to)|make your way to|meet (?:us |me )?at|you can use|use", "poi", "advice"),
    (r"open", "poi", "advice"),
    # -- hazards -------------------------------------------------------------------------
    (_DONT + r" (?:go|enter|come|approach|walk|drive|pass)(?: in| into| to| near| close to| through| inside| there| by| past| around)?|"
     + _DONT + r" get (?:in|into|to|near|close to|through|inside|there|here|by|past|around|across|over)", "hazard", "strong"),
    (r"stay (?:away|out|clear)(?: from| of)?|keep (?:away|out|clear|off)(?: from| of)?|avoid|avoiding|steer clear|"
     r"do not enter|no (?:access|entry|entrance|passage|go zone|go area|through road|way through)(?: allowed)?|"
     r"off limits|(?:is|are) (?:forbidden|prohibited|not allowed)|restricted(?: area| zone| access)?", "hazard", "strong"),
    (r"(?:not|isnt|arent|wasnt|no longer|never) (?:safe|secure|passable|accessible|usable|stable|sound)|unsafe|"
     r"impassable|inaccessible|unstable|unsound", "hazard", "strong"),
    (r"on fire|fires?|burning|burned|burnt|burns down|burned down|burning down|flames?|flaming|blaze|blazing|ablaze|"
     r"burns|inferno|wildfire|smoke|smoky|smoking|smouldering|smoldering|heat|hot spots?|very hot|too hot|embers", "hazard", "strong"),
    (r"explo(?:sion|sions|ded|ding|sive|sives)|blasts?|blew up|bomb|bombs|detonat\w*", "hazard", "strong"),
    (r"collaps(?:e|ed|es|ing)|caved in|cave in|fell down|falling down|fallen|crumbl(?:ed|ing|e)|rubble|debris|wreckage|"
     r"ruins|cracked|cracks|damaged|damage|destroyed|destruction|leaning|about to fall|could fall|might fall|going to fall|"
     r"falling|roof (?:fell|came down|is down)|came down|unstable (?:structures?|buildings?)", "hazard", "strong"),
    (r"flood(?:s|ed|ing|water|waters)?|under water|underwater|submerged|inundated|water (?:is )?(?:rising|coming in|everywhere)|"
     r"rising water|high water|overflow(?:ing|ed)?|swept away|torrent|deep water|strong current", "hazard", "strong"),
    (r"gas leaks?|leak(?:s|ing)? gas|smell(?:s)? (?:of )?gas|gas smell|leak(?:s|ing|ed)?|fumes|toxic|chemicals?|hazardous(?: materials?)?|"
     r"poison(?:ous)?|contaminated|contamination|spill(?:ed|age)?|radiation|radioactive|asbestos", "hazard", "strong"),
    (r"(?:power |electric |electrical )?(?:lines?|wires?|cables?|poles?) (?:are |is )?(?:down|fallen|sparking|exposed|live)|"
     r"downed (?:power )?(?:lines?|wires?|poles?)|live wires?|power lines?|electrical hazard|electrocut\w*|sparks|sparking",
     "hazard", "strong"),
    (r"washed (?:out|away)|(?:cant|cannot|can not|nobody can|no one can|impossible to|unable to) (?:cross|pass|drive through|get through|use)|"
     r"cut off by (?:the )?(?:water|flood|floods|flooding|river|landslides?|debris|rubble|fire)", "hazard", "strong"),
    (r"land ?slides?|mud ?slides?|rock ?slides?|rockfall|sink ?holes?|aftershocks?|tsunami|avalanche|earthquake damage", "hazard", "strong"),
    (r"(?:no|not enough|lack of|without) (?:security|safety|police)|insecurity|thieves|thief|bandits?|robbery|robberies|pillag\w*|"
     r"(?:escaped|escaping) (?:prisoners|convicts|inmates)|(?:prisoners|convicts|inmates) (?:have |has )?escaped|"
     r"(?:a |an )?(?:big |great |serious |real |huge )?risk(?! for another)|tear down|pull down|knock down|demolish\w*|"
     r"(?:largely|completely|totally|partly|partially|badly|heavily|severely) (?:destroyed|damaged|flattened|collapsed)|flattened|"
     r"(?:surrounded|cut off|hit|struck|affected) by (?:the )?(?:flood|floods|flood water|floodwaters?|water|landslides?|mudslides?|fire|storm)|"
     r"(?:came|come|has come|have come) under (?:the )?(?:water|flood|floods)|(?:is|are) flooding|flooded out|flood water", "hazard", "strong"),
    (r"loot(?:ing|ers)|armed (?:men|gangs?|people)|gunfire|gun ?shots?|shooting|gunmen|snipers?|riots?|rioting|violence|"
     r"violent|gangs?|robbers|attacks?|attacked|kidnapp\w*", "hazard", "strong"),
    (r"dangerous|danger|dangers|hazards?|risky|perilous|deadly|treacherous|closed (?:off|down)|cordoned(?: off)?|"
     r"sealed off|blocked(?: off)?|blocking|blockade|obstructed|closed|steep(?: terrain)?|dense vegetation|wild dogs", "hazard", "strong"),
    (r"be careful|careful|watch out|beware|look out|warning", "hazard", "weak"),
]

# A KB keyword recognised by these goes to the category given here, whatever list it is in.
_OVERRIDE = {"victim": "victim", "victims": "victim", "screams": "victim", "scream": "victim"}


def kb_cues(hazard: Iterable[str], poi: Iterable[str], victim: Iterable[str]) -> list[tuple[str, str, str]]:
    """Cues from a knowledge base's keyword lists, as ``(regex, category, "strong")``."""
    from sar_pz.language.text import normalize

    out = []
    for category, words in (("hazard", hazard), ("poi", poi), ("victim", victim)):
        for w in words:
            n = normalize(w).strip()
            if not n or len(n) > 60:
                continue
            cat = _OVERRIDE.get(n, category)
            out.append((re.escape(n).replace(r"\ ", r"\s+"), cat, "strong"))
    return out


def kb_exemplars(hazard: Iterable[str], poi: Iterable[str], victim: Iterable[str]) -> list[tuple[str, str]]:
    """Exemplar sentences from a knowledge base's keywords: ("there is <kw> at the place", category)."""
    from sar_pz.language.text import normalize

    out = []
    for category, words in (("hazard", hazard), ("poi", poi), ("victim", victim)):
        for w in words:
            n = normalize(w).strip()
            if n and len(n) <= 60:
                out.append((f"there is {n} at the place", _OVERRIDE.get(n, category)))
    return out


EXEMPLARS: dict[str, list[str]] = {
    "hazard": [
        "there is a fire at the place", "the place is burning", "flames are coming out of the place",
        "thick smoke is pouring out of the place", "the place is full of smoke", "the place collapsed",
        "the roof of the place caved in", "the walls of the place are cracking", "the place could fall down any minute",
        "the building at the place is about to come down", "the place is flooded", "the water is rising at the place",
        "the street by the place is under water", "there is a gas leak at the place", "it smells of gas at the place",
        "chemicals spilled at the place", "toxic fumes near the place", "an explosion at the place",
        "the place blew up", "power lines are down at the place", "live wires are hanging over the place",
        "the place is dangerous", "the place is not safe to enter", "the road to the place is blocked",
        "the place is closed off by the police", "nobody is allowed into the place", "stay away from the place",
        "do not go near the place", "a landslide hit the place", "rocks are falling onto the place",
        "there is looting at the place", "armed men at the place", "shots were fired at the place",
        "the place is extremely hot", "the ground is unstable at the place", "the place is a death trap",
        "the bridge at the place is broken", "the stairs of the place gave way", "the place is on the verge of falling apart",
        "keep out of the place", "the floor of the place is giving way", "the place is in ruins",
    ],
    "victim": [
        "someone is trapped at the place", "people are stuck inside the place", "a man is buried under the place",
        "there are injured people at the place", "a woman is hurt at the place", "a child is bleeding at the place",
        "several people died at the place", "there are bodies at the place", "my brother is missing near the place",
        "we are stranded at the place", "people at the place need help", "we need water and food at the place",
        "please send help to the place", "we have nothing to eat at the place", "the people at the place are starving",
        "there is no medicine at the place", "an old man cannot get out of the place", "we heard screams from the place",
        "someone is calling for help inside the place", "a victim was seen at the place", "many wounded at the place",
        "a family is waiting to be rescued at the place", "a pregnant woman needs a doctor at the place",
        "people are sleeping in the street at the place", "the children at the place are sick",
        "we lost our house at the place and have nowhere to go", "please come get us at the place",
        "my mother is at the place and she cannot walk", "there are survivors at the place",
        "someone is knocking from under the wreckage at the place", "people are crying for rescue at the place",
        "hundreds of people at the place have no water", "the people at the place are thirsty",
        "we are at the place and nobody has come to help us", "my family is at the place, we are hungry",
        "a child is alone at the place", "an elderly woman fainted at the place", "there are casualties at the place",
        "someone is unconscious at the place", "a person is lying on the ground at the place",
    ],
    "poi": [
        "the place is a safe area", "there is a shelter at the place", "you can take shelter at the place",
        "the place is safe", "people are sheltering at the place", "the road to the place is open",
        "there is an access route at the place", "the path through the place is clear", "there is a water source at the place",
        "clean water is available at the place", "food is being distributed at the place", "the place is a distribution point",
        "the hospital at the place is working", "the clinic at the place is open and treating patients",
        "doctors are available at the place", "the place is high ground", "go up to the place, it is above the water",
        "the place is an evacuation point", "gather at the place", "the place has beds and blankets",
        "the red cross set up a camp at the place", "tents were set up at the place", "the place is a good place to stay",
        "you can rest at the place", "the place is sturdy and undamaged", "the place survived the earthquake without damage",
        "the place has electricity and water", "the place is the meeting point", "there is a well at the place",
        "the place is a refuge", "families can stay at the place", "the place is open for everyone",
        "the place is a good place to regroup", "aid workers are at the place", "the place is where the helicopters land",
        "the way through the place is passable", "head to the place, it is secure", "the place is protected",
        "supplies arrived at the place", "the place is accepting people",
    ],
    "clear": [
        "the fire at the place is out", "the fire at the place has been put out", "the fire at the place was extinguished",
        "the place is empty now", "nobody is left at the place", "everyone was rescued from the place",
        "all the people at the place were evacuated", "it was a false alarm at the place", "the place is fine now",
        "the danger at the place is gone", "the smoke at the place has cleared", "the flood at the place has receded",
        "the water at the place went down", "the gas leak at the place was fixed", "the road to the place is no longer blocked",
        "the place is not dangerous anymore", "the place is safe again", "there is nothing wrong at the place",
        "the place is clear now", "forget what i said about the place", "i was wrong about the place",
        "there is no fire at the place", "there is nobody trapped at the place", "no one is hurt at the place",
        "they got everyone out of the place", "the rubble at the place was cleared", "the place reopened",
        "the victims at the place have been taken to hospital", "the people at the place are all safe now",
        "the threat at the place is over", "the police lifted the restriction at the place",
        "the place is back to normal", "the power lines at the place were repaired", "we can go through the place again",
        "the report about the place was not true", "there is no more danger at the place",
        "the fire brigade controlled the fire at the place", "the place no longer needs help",
    ],
    "none": [
        "i am at the place", "we walked past the place", "the place is big", "my house is near the place",
        "is there any news from the place", "where is the place", "how do i get to the place", "the place opens at nine",
        "i used to work at the place", "what is happening at the place", "has anyone heard from the place",
        "the place is next to the river", "i am going to the place tomorrow", "the place is red",
        "my friend lives at the place", "we met at the place last year", "the place has a big sign",
        "can you tell me about the place", "i can see the place from here", "the place is two streets away",
        "hello robot", "thank you", "okay", "the weather is cloudy", "i don't know", "good morning",
        "the robot is moving", "we are waiting for the bus at the place", "the place is famous",
        "is the place open", "what time is it", "i left my bag at the place", "the place belongs to my uncle",
        "they painted the place blue", "the place is on the corner", "i heard the radio at the place",
        "the place is where i grew up", "please repeat that", "i am a teacher at the place",
        "the place was built in 1950",
    ],
}


def compile_cues(extra: Iterable[tuple[str, str, str]] = ()) -> list[tuple[re.Pattern[str], str, str, int]]:
    """`CUES` (+ `extra`), compiled with word boundaries, as (regex, category, kind, order)."""
    out = []
    for order, (pattern, category, kind) in enumerate([*CUES, *extra]):
        out.append((re.compile(r"(?<![a-z0-9])(?:" + pattern + r")(?![a-z0-9])"), category, kind, order))
    return out
