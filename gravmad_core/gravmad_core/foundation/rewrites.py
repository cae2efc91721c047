"""Paraphrase rewrites: tokens in other words -> tokens the grammar reads (issue 16).

The grammar (grammar.py) reads one canonical way of saying each thing; people say it in
many. Between the tokenizer and the parser, these rules restate phrase shapes (not
sentences) in the grammar's words: a placement after the noun ('the drawer in the middle'
-> 'the middle drawer'), wishes and passives ('i want the drawer opened' -> 'open the
drawer'), sequence words ('followed by', 'and finally', 'X before pressing Y'), counts
('a pair of'), stacking phrases ('on top of one another'), the many ways of naming the most
common colour of a group, instruments ('close the jar with the lid'), contents ('the red
cup's contents'). The noun and verb alternatives are the vocabulary's and the grammar's
tables, so the rules grow with the task suite's words. Each rule is a regular expression
over the space-joined tokens; none adds a word the grammar does not already validate, so
a rewrite can only turn a refusal into a reading the grammar and the resolver then check
against the scene, never plan something outside the vocabulary.
"""

from __future__ import annotations

import re
from collections.abc import Callable

from .vocabulary import COLORS, COLOR_SYNONYMS, KNOWN_NOUN_WORDS, noun_for_word, word_forms

_NOUN = r"(?:" + "|".join(sorted(KNOWN_NOUN_WORDS, key=len, reverse=True)) + r")s?"
_COLOR = r"(?:" + "|".join(sorted(list(COLORS) + list(COLOR_SYNONYMS), key=len, reverse=True)) + r")"
_PLACE = r"(?:top|middle|center|centre|bottom)"
_COUNT = r"(?:one|two|three|four|five|\d+)"
_MOD = r"(?:(?:" + _COLOR + r"|small|large|big|little|tiny|medium|left|right|top|middle|bottom|open) )"
# the parts that a placement picks out of three (drawers, slots, wells, handles)
_PART = r"(?:drawer|drawers|slot|slots|handle|knob|well|compartment|position|bay)"
_MOST = r"(?:most common|most frequent|most popular|commonest|majority|dominant|predominant|prevailing|main)"
# 'the blocks', 'the block pile', 'the pile of blocks', 'them'
_GROUP = r"(?:(?:the|these|those|all the) (?:" + _NOUN + r" )?" + _NOUN + r"|them)"


def _verb_of(word: str, verbs: dict[str, str]) -> str | None:
    """The VERBS word a participle or inflection comes from ('opened' -> 'open', 'closed' -> 'close')."""
    return next((f for f in word_forms(word) if f in verbs), None)


def _wish(text: str, verbs: dict[str, str]) -> str:
    """'i want the middle drawer opened', 'i would like the steak put on the grill', 'the drawer in
    the middle needs to be opened', 'the middle drawer should be shut' -> the command."""
    m = re.match(r"^(?:i|we) (?:would like|want|need|wish|would love) (the .*)$", text) \
        or re.match(r"^(the .*?) (?:needs to be|need to be|has to be|must be|should be|is to be) (.*)$", text)
    if not m:
        return text
    words = " ".join(m.groups()).split()
    for j, w in enumerate(words[1:], 1):
        verb = "open" if w == "open" else ("close" if w in ("closed", "shut") else _verb_of(w, verbs))
        if verb is not None and noun_for_word(words[j - 1]) is not None:
            return " ".join([verb] + words[:j] + words[j + 1:])
    return text


def _topic(text: str, verbs: dict[str, str]) -> str:
    """'the middle drawer, open it' / 'the steak is done, take it off the grill': the named
    object is what 'it' stands for."""
    m = re.match(r"^(the (?:\w+ ){0,3}?" + _NOUN + r")(?: is (?:done|ready|cooked|finished))? , (\w+) (.*)$", text)
    if not m or m.group(2) not in verbs or not re.search(r"\bit\b", m.group(3)):
        return text
    return f"{m.group(2)} " + re.sub(r"\bit\b", m.group(1), m.group(3), count=1)


def _events(text: str, verbs: dict[str, str]) -> str:
    """'once the maroon jar is closed, press the button' -> 'close the maroon jar then press the button';
    'before closing X, do Y' -> 'Y then close X'; 'do Y after closing X' -> 'close X then Y'."""
    m = re.match(r"^before (\w+) (.*?) , (.*)$", text)
    if m and m.group(1) in verbs:
        return f"{m.group(3)} then {m.group(1)} {m.group(2)}"
    m = re.match(r"^(\w+ .*?)(?: ,)? (?:after|once you have|once|when you have) (\w+) (.*)$", text)
    if m and m.group(2) in verbs and m.group(1).split()[0] in verbs and " then " not in m.group(3):
        return f"{m.group(2)} {m.group(3)} then {m.group(1)}"
    m = re.match(r"^(?:once|when|after) (the .*?) (?:is|are|has been|have been) (\w+) ,? (.*)$", text)
    if not m:
        return text
    verb = "close" if m.group(2) in ("closed", "shut") else ("open" if m.group(2) == "open" else _verb_of(m.group(2), verbs))
    return f"{verb} {m.group(1)} then {m.group(3)}" if verb else text


def _tower_count(m: re.Match) -> str:
    """'a two block maroon tower', 'a two-block tower out of maroon cubes' -> 'a tower out of two maroon blocks'."""
    count, color1, color2, rest = m.group(1), m.group(2) or "", m.group(3) or "", m.group(4) or ""
    color = (color1 or color2).strip()
    return f"a tower out of {count} {color + ' ' if color else ''}{rest or 'blocks'}"


def _distribute(text: str, verbs: dict[str, str]) -> str:
    """'first the navy button, then the cyan button - press them' -> each with the verb."""
    m = re.match(r"^(?:first )?(the .*?) ,? (\w+) (?:them|them all|all of them|those)(?: in (?:that|this) order)?$", text)
    if not m or m.group(2) not in verbs:
        return text
    parts = [p.strip() for p in re.split(r" , then | then | , ", m.group(1)) if p.strip()]
    return " then ".join(f"{m.group(2)} {p}" for p in parts)


# (pattern, replacement) over the space-joined tokens, in order.
RULES: tuple[tuple[str, str | Callable[[re.Match], str]], ...] = (
    # sequence words (before fillers could take them)
    (r" ?,? (?:and )?(?:then )?(?:finally|lastly|afterwards|afterward|subsequently|eventually)\b", " then"),
    (r" ?,? (?:and )?(?:once|when|after) (?:that is|that has been|you are|you have|it is) (?:done|finished|over)\b ?,?",
     " then "),
    (r" ?,? (?:and )?(?:followed by|and after it|after which)\b", " then"),
    (r"(?<=\w )before (\w+) (?=the |it )", r"then \1 "),
    (r" ?,? (?:and )?(?:next|second|secondly|third|thirdly|last)(?= (?:the|press|push|hit|tap|put|place|close|open) )",
     " then"),
    (r"\b(first|second|third|last)(?= ,| and| then|$)", ""),
    (r"^(?:start|begin) with (the .*?) ,? then (\w+)\b", r"\2 \1 then \2"),
    (r"^(?:starting|beginning) with the (smallest|littlest|tiniest) , (.*)$", r"\2 from smallest to largest"),
    (r"^(?:starting|beginning) with the (largest|biggest) , (.*)$", r"\2 from largest to smallest"),
    # verbs in other words
    (r"\b(?:take|get|grab|catch|keep) (?:a )?hold of\b", "grasp"),
    (r"\bup off\b", "off"),
    (r"\b(pull|draw|yank|slide) (.*?) (?:towards?|to) (?:you|yourself|me|us)\b", r"\1 \2 out"),
    (r"\bto (open|shut|close) (?:it|them)$", lambda m: "open" if m.group(1) == "open" else "shut"),
    (r"\b(?:top|cap) (it|them|the tower|the stack) (?:off )?with (the .*?|an? .*?)(?= if|$)", r"put \2 on top"),
    (r"\bto the top\b(?! of)", "on top"),
    (r"^go (?=\w+ (?:the|a|an|it|on|up|down|in|out|two|2)\b)", ""),
    (r"\bcolor the same as\b", "the same color as"),
    (r"\b(?:finish|end) (?:it |the tower |the stack )?(?:off )?with (the .*?|an? .*?) on top\b", r"put \1 on top"),
    # placements said after the noun, and ordinals of three
    (r"\bthe ((?:" + _MOD[3:-2] + r" )*)(" + _PART + r") (?:that is |which is |located |sitting |that sits |which sits |that is located )?(?:in|at) the ("
     + _PLACE + r")\b(?! (?:\w+ )?" + _NOUN + r")", r"the \3 \1\2"),
    (r"\bthe ((?:" + _MOD[3:-2] + r" )*)(" + _NOUN + r") (?:that is |which is )?between the top and (?:the )?bottom"
     r"(?: ones| one| " + _NOUN + r")?", r"the middle \1\2"),
    (r"\bthe (handle|knob) (?:on|of) the ((?:\w+ ){0,2}?)(drawer)\b", r"the \2\3 handle"),
    (r"\bthe (?:matching|corresponding) (" + _NOUN + r") (?:for|to) the\b", r"the \1 matching the"),
    (r"\bwhichever (" + _NOUN + r") (is|matches|has)\b", r"the \1 that \2"),
    (r"\bwhere (the (?:\w+ ){0,3}?" + _NOUN + r") is\b", r"\1"),
    (r"\b(the (?:\w+ ){0,3}?" + _NOUN + r") (?:sitting|standing|located|lying|placed) (closest|nearest|next|near|by)\b",
     r"\1 that is \2"),
    (r"\bthat is (?:sticking|pulled|slid|hanging) out\b", "that is open"),
    (r"\b(?:its|their) (contents|liquid|water)\b", r"the contents of it"),
    (r"\b(?:its|their) (lid|cap|holder)\b", r"the \1"),
    (r"\bif (?:find|see|spot) (?:a|an|any) ((?:\w+ ){0,3}?" + _NOUN + r")\b", r"if a \1 exists"),
    (r"\bthe ((?:\w+ ){0,2}?)(cup|mug|glass|tumbler) 's (contents|liquid|water)\b", r"the contents of the \1\2"),
    (r"\b(?:what is|everything|all the liquid|the liquid|the water|the contents) (?:in|from|inside) the\b",
     "the contents of the"),
    (r"^(pour|empty|tip) (?:out )?from the\b", r"\1 the contents of the"),
    (r"\b(?:out of|from) (the (?:\w+ ){0,2}?" + _NOUN + r") and (into|onto|to|in)\b", r"of \1 \2"),
    (r"\b(?:out|over) (into|onto)\b", r"\1"),
    (r"\band (onto|into|on to)\b", r"\1"),
    (r"^((?!cover\b).*?\bjars?\b(?:(?! then | , ).)*?) (?:with|using) (?:the|a) (?:lid|cap)\b", r"\1"),
    (r"\b(close|seal|shut|cap) (the (?:\w+ ){0,4}?jars?(?: \w+){0,4}?) (?:with|using) (?:it|that)(?= then| and|$| ,)",
     r"\1 \2"),
    (r"\busing (the (?:\w+ ){0,3}?" + _NOUN + r") as (?:its|the|a) base\b", r"with \1 as its base"),
    # counts and stacks
    (r"\b(?:a|one) (?:pair|couple) of\b", "two"),
    (r"\b(" + _COUNT + r") of the " + _COUNT + r"\b", r"\1 of the"),
    (r"\bthe (" + _COUNT + r") (other|remaining)\b", r"the \2 \1"),
    (r"\b(?:a|one) ((?:" + _COLOR + r" )?)(block|cube) on top of another \1(?:block|cube)\b", r"two \1\2s on top of each other"),
    (r"\b(?:on top of |on |onto )?one another\b", "on top of each other"),
    (r"\bone on top of the other\b", "on top of each other"),
    (r"\b(?:into|in|to form|to make|to build|forming) (?:a|one) (?:tower|stack|pile|column)\b", "in a stack"),
    (r"\ba (" + _COUNT + r") (?:block|cube|blocks|cubes)((?: " + _COLOR + r")?) (?:tower|stack)(?: (?:out of|of|from|with|using)"
     r"(?: the)?((?: " + _COLOR + r")?) ((?:block|cube)s))?", _tower_count),
    # conditions
    (r"\bif (?:there is|there are|you can find|you see|you find) (?:a|an|any) (?!one\b)((?:\w+ ){0,3}?" + _NOUN
     + r")\b(?! exists)", r"if a \1 exists"),
    (r"\bif (?:one exists|it is there|it is present|there is any|any exists|you have one|you can)$", "if it exists"),
    (r"\bif (?:one exists|it is there|it is present|there is any|any exists)(?= )", "if it exists"),
    # the most common colour of a group, in its many words -> 'the most common color among GROUP'
    (r"\bthe (" + _NOUN + r") (pile|heap|group|set|bunch|collection)\b", r"the \1s"),
    (r"\bthe (?:pile|heap|group|set|bunch|collection) of (" + _NOUN + r")\b", r"the \1"),
    (r"\b(?:the|which) color (?:that )?most (?:of )?(?:the )?(" + _NOUN + r") (?:share|have|are|show|have in common)\b",
     r"the most common color among the \1"),
    (r"\b(?:the )?(?:(" + _NOUN + r") )?" + _MOST + r" (?:(" + _NOUN + r") )?color\b(?! (?:in|among|of|for) )",
     lambda m: f"the most common color among the {_plural(m.group(1) or m.group(2))}" if (m.group(1) or m.group(2))
     else m.group(0)),
    (r"\bthe " + _MOST + r" color (?:in|among|of|for) ", "the most common color among "),
    (r"\b(" + _GROUP + r") 's the most common color\b", r"the most common color among \1"),
    (r"\b(" + _GROUP + r") 's most common color\b", r"the most common color among \1"),
    (r"\btheir most common color\b", "the most common color among them"),
    (r"\bwhose color (?:the )?most (?:of )?(?:the )?(" + _NOUN + r") (?:share|have|are|show)\b",
     r"whose color is the most common among the \1"),
    (r"\bmost (?:of )?(?:the )?(" + _NOUN + r")(?= |$)(?! (?:share|have|are))", r"the most common color among the \1"),
    (r"\bwhose color (?:is )?(?:the )?most common (?:in|among) ", "whose color is the most common among "),
    (r"\bwhose color (?:appears|occurs|shows up) (?:the )?most (?:often |frequently )?(?:in|among) ",
     "whose color is the most common among "),
    (r"\b(?:that|which) (?:is|has|matches) (?:the )?(?:same )?(?:color (?:as )?)?the most common color among ",
     "whose color is the most common among "),
    (r"\b(?:with|of|in|matching|that matches|which matches|whose color matches|whose color is|color like|"
     r"with the same color as|the same color as|that is the same color as|of the same color as|"
     r"that is color like|that is) the most common color among ", "whose color is the most common among "),
    (r"\b(?:with|matching|that matches|which matches|that has|which has|in) that color\b", "of that color"),
    # colour of another object
    (r"\b(?:that|which) (?:is|has) the color of (the (?:\w+ ){0,2}?" + _NOUN + r")\b", r"with the same color as \1"),
    (r"\bwhose color is (the (?:\w+ ){0,2}?" + _NOUN + r") 's color\b", r"with the same color as \1"),
    (r"\b(?:that|which) shares (?:its|a|the) color with\b", "with the same color as"),
    (r"\b(?:of|in|with) (the (?:\w+ ){0,2}?" + _NOUN + r") 's color\b", r"with the same color as \1"),
    (r"\bthe color of (the (?:\w+ ){0,2}?" + _NOUN + r")\b(?! 's)", r"\1 's color"),
)
_COMPILED = tuple((re.compile(p), r) for p, r in RULES)


def _plural(word: str) -> str:
    return word if word.endswith("s") else word + "s"


def rewrite(tokens: list[str], verbs: dict[str, str]) -> list[str]:
    """The tokens with every rule applied once, in order (the grammar then reads them)."""
    text = " ".join(tokens)
    for pattern, repl in _COMPILED:
        text = pattern.sub(repl, text)
    text = " ".join(text.split())
    for fn in (_wish, _topic, _events, _distribute):
        text = fn(text, verbs)
    if re.search(r"\b(?:find|identify|figure|determine|look)\b.*\bcolor\b", text):
        # after finding a colour: 'stack the other cups on that cup' = on the cup of that colour
        text = re.sub(r"\bthat (" + _NOUN + r")\b(?! color)", r"the \1 of that color", text)
    text = re.sub(r"\bthe the\b", "the", text)
    return text.split()
