"""The offline planner's grammar: instruction text -> commands with noun phrases.

A small recursive-descent parser, deterministic and total: it returns commands or raises
GrammarError with what it could not read. Coverage:
- verbs: press/push (down), open, close/shut, pull/slide ... open, push/slide ... shut,
  grip/grasp/pick up, take ... off, remove ... from, put/place/set/lay ... on/in/beside,
  stack ... on, slide/push/move ... to/onto/towards/until it is on, cover ... with;
- noun phrases: determiners and counts ('the', 'a', 'two', 'both', 'all', plurals),
  colours, placement (top/middle/bottom), size (small/large), left/right, and relations:
  'closer to X', 'with the same color as X', 'whose color matches X', "that has X's
  color", 'of the most common color', 'if it exists'; pronouns 'it'/'them', 'one';
- sequences: ', then', 'then', 'and then', 'after that', ';', and 'and' before a verb.
What is meant by each word against a scene is the resolver's business (planner.py).
"""

from __future__ import annotations

import dataclasses
import itertools
import re
from dataclasses import dataclass, field

from .rewrites import rewrite
from .vocabulary import COLOR_PHRASES, KNOWN_NOUN_WORDS, color_word, noun_for_word, word_forms


class GrammarError(ValueError):
    """The instruction is outside the grammar; the message says where."""


PLACEMENTS = {
    "top": "top", "topmost": "top", "upper": "top", "uppermost": "top", "highest": "top",
    "middle": "middle", "center": "middle", "centre": "middle", "central": "middle",
    "bottom": "bottom", "bottommost": "bottom", "lowest": "bottom", "lower": "bottom",
}
SIZES = {"small": "small", "smaller": "small", "smallest": "small", "little": "small", "tiny": "small",
         "tiniest": "small", "littlest": "small", "medium": "medium", "mid": "medium", "huge": "large",
         "big": "large", "bigger": "large", "biggest": "large", "large": "large", "larger": "large",
         "largest": "large"}
SIDES = {"left": "left", "leftmost": "left", "right": "right", "rightmost": "right"}
COUNTS = {"one": 1, "two": 2, "three": 3, "four": 4, "five": 5, "both": 2}
DETERMINERS = {"the", "a", "an", "any", "all", "every", "each", "some"}
NEGATIONS = {"not", "never", "don't", "dont", "without", "nothing", "no"}
FILLERS = {"please", "now", "first", "firstly", "finally", "next", "then", "and", "also", "just", "carefully",
           "robot", "gently", "quickly", "slowly", "you", "can", "could", "after"}
ADJECTIVES = {"tall", "high", "vertical", "single", "neat", "big", "small"}  # of a tower: they change nothing
ORDINAL_ADVERBS = {"first", "last", "next", "second", "third", "afterwards", "after", "before"}
POSTURES = {"sitting", "lying", "resting", "standing", "placed", "located"}

# verb word -> verb class; a class with particles may change by its particle
VERBS: dict[str, str] = {
    "press": "press", "hit": "press", "tap": "press", "depress": "press",
    "push": "push", "shove": "push",
    "open": "open",
    "close": "close", "shut": "close",
    "pull": "pull", "draw": "pull", "yank": "pull",
    "slide": "slide", "move": "move", "drag": "slide",
    "grip": "grasp", "grasp": "grasp", "grab": "grasp", "hold": "grasp", "pick": "grasp", "lift": "grasp",
    "take": "take", "remove": "take", "get": "take",
    "put": "place", "place": "place", "set": "place", "lay": "place", "drop": "place", "leave": "place",
    "stack": "stack", "arrange": "stack",
    "cover": "cover",
    # the rest of the task suite
    "screw": "screw", "seal": "close", "insert": "place", "add": "place",
    "build": "build", "make": "build", "create": "build",
    "pour": "pour", "empty": "pour",
    "use": "use",
    "identify": "note", "find": "note",
    # other words people use for these (issue 16)
    "click": "press", "punch": "press", "poke": "press", "activate": "press",
    "nudge": "slide", "scoot": "slide", "shift": "slide", "guide": "slide",
    "seize": "grasp", "collect": "grasp",
    "position": "place", "rest": "place", "deposit": "place", "stand": "place", "store": "place", "stow": "place",
    "pop": "place", "lower": "place", "transfer": "place", "bring": "place", "carry": "place", "fit": "place",
    "thread": "place", "slot": "place", "return": "place",
    "pile": "stack", "nest": "stack",
    "cap": "close",
    "install": "screw", "twist": "screw",
    "tip": "pour", "decant": "pour",
    "figure": "note", "determine": "note", "look": "note", "locate": "note",
    "slam": "push", "tuck": "place", "stash": "place", "plunk": "place", "plop": "place",
    "ignore": "ignore",
}
PLACING = ("place", "stack", "move", "slide", "push", "screw", "pour")  # verbs that take the object along
_SIMULTANEOUS = re.compile(r"\b(at the same time|simultaneously|at once|in parallel)\b")
PARTICLES = {"up", "down", "open", "shut", "closed", "in", "out", "off", "away", "aside", "over"}


@dataclass
class NounPhrase:
    """A reference to objects: kind (vocabulary noun) and constraints on them."""

    text: str
    kind: str | None = None
    pronoun: bool = False
    count: int | None = None  # None: exactly one ('the'); 0: all ('all', plurals)
    indefinite: bool = False  # 'a', 'any': one of several is fine
    colors: list[str] = field(default_factory=list)
    placements: list[str] = field(default_factory=list)
    sizes: list[str] = field(default_factory=list)
    sides: list[str] = field(default_factory=list)
    same_color_as: NounPhrase | None = None
    most_common_color: bool = False
    closer_to: NounPhrase | None = None
    optional: bool = False  # 'if it exists'
    owner_kind: str | None = None  # 'jar' in 'the red jar lid', 'rack' in 'the left slot of the rack'
    other: bool = False  # 'the other cups', 'the remaining two cups': not the destination
    by_size: str | None = None  # 'ascending' / 'descending': 'in order of their size, from smallest to largest'
    state: str | None = None  # 'open': 'the open drawer', 'the drawer that is open'
    rank: tuple[str, int] | None = None  # ('top', 2): 'the second drawer from the top'
    size_rank: int = 0  # 1: 'the next smallest', 'the second largest'
    resting_on: NounPhrase | None = None  # 'the steak that is on the grill'


@dataclass
class Command:
    """One clause: a verb class, what it acts on, and where to (if anywhere)."""

    text: str
    verb: str  # a VERBS class
    verb_word: str
    object: NounPhrase
    destination: NounPhrase | None = None
    relation: str | None = None  # 'on', 'in', 'to', 'beside' for the destination
    source: NounPhrase | None = None  # 'from X', 'off X'
    particles: list[str] = field(default_factory=list)
    stack: bool = False  # 'on top of each other', 'in a vertical stack': the objects make one tower


# Politeness, address, hedges and manner: removed wherever they stand, longest first.
FILLER_PHRASES: tuple[tuple[str, ...], ...] = tuple(sorted((tuple(f.split()) for f in (
    "would you be so kind as to", "be so kind as to", "would you mind", "do you mind", "i would like you to",
    "i want you to", "i need you to", "we need you to", "could you please", "can you please", "could you",
    "can you", "would you", "will you", "you should", "you need to", "you must", "you have to", "go ahead and",
    "go and", "if you can", "if you could", "if you would", "if you do not mind", "when you are ready",
    "for me", "for us", "thank you", "thanks", "please", "kindly", "pls", "hey", "hi", "hello", "okay", "ok",
    "alright", "just", "simply", "carefully", "gently", "quickly", "slowly", "softly", "again", "robot",
    "now", "also", "try to", "make sure to", "be sure to", "one by one", "one at a time", "one after another",
    "one after the other", "as well", "back", "all the way", "right away", "in that order", "in this order",
    "too", "the piece of", "a piece of", "piece of", "for cooking", "to cook", "to one side", "together",
    "lit", "glowing", "illuminated", "hot", "raw", "cooked", "that is all",
)), key=len, reverse=True))
_CONTRACTIONS = ((r"\blet's\b", "let us"), (r"\b(it|that|there|what|here)'s\b", r"\1 is"), (r"'d\b", " would"),
                 (r"'ll\b", " will"), (r"'re\b", " are"), (r"'m\b", " am"), (r"'ve\b", " have"),
                 (r"\bdon't mind\b", "do not mind"))


def tokenize(text: str) -> list[str]:
    """Lower-case words, "'s" and sentence punctuation (',' ';' '.') as tokens; contractions
    expanded, filler phrases removed, two-word colour names made one."""
    text = text.lower().replace("colour", "color").replace("’", "'")
    for pattern, repl in _CONTRACTIONS:
        text = re.sub(pattern, repl, text)
    text = re.sub(r"\bcolor(ed|s)?\b", "color", text)
    text = re.sub(r"\b([a-z]+s)'(?=\s|$)", r"\1 's", text)  # "the blocks' colour"
    text = re.sub(r"\s[-\u2013\u2014]+\s|:", " , ", text)  # a spaced dash or a colon: a pause
    tokens = re.findall(r"[a-z]+(?:'t)?|\d+|'s|[,;.]", text)
    leftover = re.sub(r"[a-z]+(?:'t)?|\d+|'s|[,;.!?:\-\"()]|\s", "", text)
    if leftover:
        raise GrammarError(f"cannot read the characters {leftover[:20]!r}")
    out: list[str] = []
    i = 0
    while i < len(tokens):
        filler = next((f for f in FILLER_PHRASES if tuple(tokens[i:i + len(f)]) == f), None)
        if filler is not None:
            i += len(filler)
        elif tuple(tokens[i:i + 2]) in COLOR_PHRASES:
            out.append(COLOR_PHRASES[tuple(tokens[i:i + 2])])
            i += 2
        else:
            out.append(_canonical(tokens[i]))
            i += 1
    return out


def _canonical(token: str) -> str:
    """A verb's inflection as the verb ('pressing' -> 'press', 'opened' -> 'open'); other
    tokens unchanged (nouns are matched by vocabulary.noun_for_word)."""
    if token in VERBS or token in PARTICLES or noun_for_word(token) is not None or color_word(token):
        return token
    return next((f for f in word_forms(token)[1:] if f in VERBS), token)


def split_clauses(tokens: list[str]) -> list[list[str]]:
    """Split at sequence words: ', then', 'then', 'and then', 'after that', ';', '.', and
    at 'and' or ',' directly before a verb."""
    clauses: list[list[str]] = [[]]
    i = 0
    while i < len(tokens):
        t = tokens[i]
        nxt = tokens[i + 1] if i + 1 < len(tokens) else None
        if t in (";", ".") or t == "then" or (t == "after" and nxt == "that"):
            clauses.append([])
            i += 2 if t == "after" else 1
            continue
        if t in (",", "and") and (nxt in VERBS or nxt in ("then", "after", "if")) \
                and not (nxt == "if" and _tail_condition(tokens, i + 1)):
            clauses.append([])
            i += 1
            continue
        if t == ",":
            if clauses[-1] and clauses[-1][0] in VERBS and VERBS[clauses[-1][0]] in LISTABLE \
                    and nxt not in (None, "and", "if"):
                clauses[-1].append("and")  # 'press the red, the green and the blue button'
            i += 1
            continue
        clauses[-1].append(t)
        i += 1
    clauses = [c[:-1] if c and c[-1] == "and" else c for c in clauses]  # 'X and, if ..., Y'
    return [part for c in clauses if c for part in _coordinated(c)]


LISTABLE = ("press", "push", "open", "close", "pull")  # verbs with no destination: their objects may be listed


def _coordinated(clause: list[str]) -> list[list[str]]:
    """'press the red, green and blue buttons' -> one clause a button, in order; 'open the top
    and the bottom drawer' likewise; a part without its noun takes the last part's ('the red',
    'green', 'blue buttons'). Only for verbs without a destination, which could not be shared."""
    if clause[0] not in VERBS and "and" in clause and not any(t in VERBS for t in clause):
        # 'then cyan, and blue last': a list whose verb carries over from the clause before
        parts = [list(g) for k, g in itertools.groupby(clause, lambda t: t == "and") if not k]
        if len(parts) > 1 and all(any(_is_attribute(t) or noun_for_word(t) for t in p) for p in parts):
            return parts
        return [clause]
    if clause[0] in VERBS and VERBS[clause[0]] in ("place", "stack") and "and" in clause:
        return _shared_destination(clause)
    if clause[0] not in VERBS or VERBS[clause[0]] not in LISTABLE or "and" not in clause:
        return [clause]
    j = 1
    while j < len(clause) and clause[j] in PARTICLES and clause[j] != "open":
        j += 1
    head, parts, part = clause[:j], [], []
    for t in clause[j:]:
        if t == "and" and part:
            parts.append(part)
            part = []
        elif t != "and":
            part.append(t)
    parts.append(part)
    if any(p and p[0] in ("from", "in", "by", "starting", "going", "ending") for p in parts[1:]):
        return [clause]  # '... from the smallest to the largest and from the largest ...': one clause's order
    nouns = [t for t in parts[-1] if noun_for_word(t) is not None]
    bare = [p for p in parts if not any(noun_for_word(t) for t in p)]
    if len(parts) > 2 and parts[0][-1:] and noun_for_word(parts[0][-1]) is not None \
            and all(t in DETERMINERS for t in parts[0][:-1]) and len(bare) == len(parts) - 1 \
            and all(any(_is_attribute(t) for t in p) for p in parts[1:]):
        # 'press the buttons: navy, cyan, blue'
        return [head + p + [noun_for_word(parts[0][-1]).words[0]] for p in parts[1:]]
    if len(parts) >= 2 and not nouns and all(any(_is_attribute(t) for t in p) for p in parts):
        return [head + p for p in parts]  # 'press navy, cyan and blue': the kind is whatever has the colour
    if len(parts) < 2 or not nouns:
        return [clause]
    noun = noun_for_word(nouns[-1]).words[0]
    return [head + (p if any(noun_for_word(t) for t in p) else p + [noun]) for p in parts]


_SHARED_RELATIONS = ("on", "onto", "into", "in", "inside")


def _shared_destination(clause: list[str]) -> list[list[str]]:
    """'put the gray cup and the pink cup into the maroon cup' -> one placing a named object,
    in order, each to the destination named once at the end."""
    r = next((k for k, t in enumerate(clause) if t in _SHARED_RELATIONS), None)
    if r is None or "and" not in clause[1:r] or "and" in clause[r:]:
        return [clause]
    parts, part = [], []
    for t in clause[1:r]:
        if t == "and":
            parts.append(part)
            part = []
        else:
            part.append(t)
    parts.append(part)
    if len(parts) < 2 or not all(p and p[0] in DETERMINERS and noun_for_word(p[-1]) is not None for p in parts):
        return [clause]
    return [clause[:1] + p + clause[r:] for p in parts]


def _tail_condition(tokens: list[str], i: int) -> bool:
    """Whether tokens[i:] start with a trailing condition ('if it exists') rather than a
    leading one ('if a black cube exists, add it')."""
    return tokens[i + 1:i + 3] in (["it", "exists"], ["there", "is"], ["present"], ["any"], ["possible"],
                                   ["they", "exist"]) or tokens[i + 1:i + 2] in (["present"], ["any"], ["possible"])


class _Cursor:
    def __init__(self, tokens: list[str]) -> None:
        self.tokens, self.i = tokens, 0

    def peek(self, k: int = 0) -> str | None:
        j = self.i + k
        return self.tokens[j] if j < len(self.tokens) else None

    def take(self, *words: str) -> bool:
        """Consume the words in order if they are next."""
        if all(self.peek(k) == w for k, w in enumerate(words)):
            self.i += len(words)
            return True
        return False

    def next(self) -> str:
        t = self.peek()
        if t is None:
            raise GrammarError("unexpected end of the instruction")
        self.i += 1
        return t

    def done(self) -> bool:
        return self.i >= len(self.tokens)

    def rest(self) -> str:
        return " ".join(self.tokens[self.i:])


def parse(text: str) -> list[Command]:
    """Commands of an instruction, in order (GrammarError when it is outside the grammar)."""
    tokens = rewrite(tokenize(text), VERBS)
    if "or" in tokens or "either" in tokens:
        raise GrammarError("'or' leaves the choice open: say which one to act on")
    negated = [t for t in tokens if t in NEGATIONS]
    if negated:
        raise GrammarError(f"negations ({negated[0]!r}) are not supported: say what to do, not what not to do")
    commands: list[Command] = []
    clauses = split_clauses(tokens)
    together = _SIMULTANEOUS.search(" ".join(tokens))
    if together:
        if len(clauses) > 1:
            raise GrammarError(f"contradictory: {len(clauses)} actions cannot be done {together.group(0)}; "
                               "say them in order")
        clauses = split_clauses(_SIMULTANEOUS.sub("", " ".join(tokens)).split())
    for k in range(len(clauses) - 1):
        if clauses[k][0] == "if" and not any(t in VERBS for t in clauses[k]):
            clauses[k], clauses[k + 1] = [], clauses[k] + clauses[k + 1]  # 'if X exists, add it ...'
    clauses = [c for c in clauses if c]
    for k, clause in enumerate(clauses):
        if k + 1 < len(clauses) and clause[0] in VERBS and all(t in PARTICLES for t in clause[1:]):
            nxt = clauses[k + 1]
            if VERBS[clause[0]] in ("grasp", "take") and nxt[0] in VERBS and VERBS[nxt[0]] in PLACING:
                continue  # 'pick up and set down two red blocks ...': the placing grasps them
            # 'open and close the top drawer': the bare verb acts on the next clause's object
            j = 1
            while j < len(nxt) and nxt[j] in PARTICLES and nxt[j] not in ("in", "open"):
                j += 1
            clause = clause + nxt[j:] if nxt[0] in VERBS else clause + nxt
        commands.append(_parse_clause(clause, commands[-1] if commands else None))
    if not commands:
        raise GrammarError("no action found in the instruction")
    for before, cmd in zip(commands, commands[1:]):
        if cmd.object.kind == "one" and cmd.object.placements == ["middle"] and before.object.sizes:
            cmd.object.placements, cmd.object.sizes = [], ["medium"]  # 'the smallest, then the middle one'
    return commands


def _gerund(word: str | None) -> str | None:
    """The verb of 'grasping', 'placing' ..., if it is one."""
    if word is None or not word.endswith("ing"):
        return None
    for stem in (word[:-3], word[:-3] + "e"):
        if stem in VERBS:
            return stem
    return None


def _parse_clause(tokens: list[str], previous: Command | None) -> Command:
    c = _Cursor(tokens)
    while c.peek() in FILLERS and c.peek() not in VERBS:
        c.next()
    condition = None
    if c.take("if"):
        # 'if a black cube exists, add it to the tower': 'it' is the optional object
        condition = _noun_phrase(c)
        condition.optional = True
        if not (c.take("exists") or c.take("is", "there") or c.take("exist")):
            raise GrammarError(f"cannot read the condition in {' '.join(tokens)!r}")
    if _gerund(c.peek()) is not None:
        tokens = list(tokens)
        tokens[c.i] = _gerund(c.peek())  # 'grasping the lid, ...'
        c = _Cursor(tokens[c.i:])
    cmd = _parse_verb_clause(c, tokens, previous)
    if condition is not None and cmd.object.pronoun:
        cmd.object = condition
    return cmd


def _parse_verb_clause(c: _Cursor, tokens: list[str], previous: Command | None) -> Command:
    word = c.peek()
    if word in VERBS:
        c.next()
        verb_word = word
    elif previous is not None and (word in DETERMINERS or word in COUNTS or word is None or _is_attribute(word)
                                   or (word == "on" and previous.verb in ("press", "push"))):
        # 'push the red button, then the violet button': the verb carries over
        verb_word = previous.verb_word
    else:
        known = ", ".join(sorted(VERBS))
        raise GrammarError(f"unsupported action {word!r} in {' '.join(tokens)!r}; known verbs: {known}")
    cmd = Command(text=" ".join(tokens), verb=VERBS[verb_word], verb_word=verb_word,
                  object=NounPhrase(text=""))
    if cmd.verb == "ignore":
        # 'ignore the button and the block': nothing to do with them (their words must still be known)
        cmd.object = _noun_phrase(c)
        while c.take("and") or c.take(","):
            _noun_phrase(c)
        if not c.done():
            raise GrammarError(f"cannot read {c.rest()!r} in {cmd.text!r}")
        return cmd
    if cmd.verb == "note":
        # 'identify the most common color in the block pile', 'find the colour most of the
        # blocks share': what 'that color' means in the next clause; 'look at the light': its
        # colour; 'find the button matching the light': that button ('press it')
        c.take("out")
        start = c.i
        if verb_word == "look":
            if not c.take("at"):
                raise GrammarError(f"look at what, in {cmd.text!r}?")
            cmd.object = _noun_phrase(c)
            cmd.verb = "look"
        else:
            try:
                cmd.object = _noted_color(c, cmd.text)
            except GrammarError:
                c.i = start
                cmd.object = _noun_phrase(c)
                cmd.verb = "find"
        if not c.done():
            raise GrammarError(f"cannot read {c.rest()!r} in {cmd.text!r}")
        return cmd
    if cmd.verb == "build":
        # 'build a tall tower out of two red cubes', 'create a stack of cups with X as its base'
        c.take("a") or c.take("the")
        while c.peek() in ADJECTIVES:
            c.next()
        if noun_for_word(c.peek() or "") is None or noun_for_word(c.next()).kind != "tower" \
                or not (c.take("out", "of") or c.take("of") or c.take("from") or c.take("with") or c.take("using")):
            raise GrammarError(f"expected 'build a tower of X' in {cmd.text!r}")
        cmd.verb, cmd.stack = "stack", True
    if cmd.verb == "use":
        # 'use it to seal the red jar': put it on the jar
        instrument = _noun_phrase(c)
        if not c.take("to") or c.peek() not in VERBS:
            raise GrammarError(f"expected 'use X to VERB Y' in {cmd.text!r}")
        inner = _parse_verb_clause(_Cursor(c.tokens[c.i:]), c.tokens[c.i:], previous)
        if inner.verb != "close":
            raise GrammarError(f"cannot read 'use ... to {inner.verb_word}' in {cmd.text!r}")
        cmd.verb, cmd.verb_word, cmd.object = "place", "put", instrument
        cmd.destination, cmd.relation = inner.object, "on"
        return cmd
    if cmd.verb == "screw" and c.peek() in ("in", "on") and c.peek(1) is not None:
        cmd.particles.append(c.next())  # 'screw in the bulb', 'screw on the jar lid'

    # Particles may come before the object ('pick up the chicken', 'push down the button').
    while c.peek() in PARTICLES and (c.peek() not in ("in", "open") or c.peek(1) in DETERMINERS) \
            and c.peek(1) is not None:
        cmd.particles.append(c.next())
    if cmd.verb in ("press", "push", "pull"):
        c.take("on")  # 'press (down) on the red button', 'pull on the handle'

    if verb_word == "cover":
        # 'cover the green target with the block (by pushing the block ...)'
        cmd.destination, cmd.relation = _noun_phrase(c, destination=True), "on"
        if not c.take("with"):
            raise GrammarError(f"expected 'cover X with Y' in {cmd.text!r}")
        cmd.object = _noun_phrase(c)
    elif not cmd.object.kind:
        # what has no destination may be picked by what it is near: 'close the jar by the banana'
        cmd.object = _noun_phrase(c, near=cmd.verb in ("close", "open", "press", "pull"))
        if cmd.object.resting_on is not None and cmd.verb in ("take", "grasp"):
            cmd.source = cmd.object.resting_on  # 'remove the steak that is on the grill': off the grill
    _clause_tail(c, cmd)
    return cmd


def _noted_color(c: _Cursor, text: str) -> NounPhrase:
    """'the most common color in/among the X', 'the color most of the X share'."""
    c.take("the")
    if c.take("most", "common", "color") or c.take("color", "most", "common"):
        if not (c.take("in") or c.take("among") or c.take("of")):
            raise GrammarError(f"the most common colour of what, in {text!r}?")
        np = _noun_phrase(c, possessive=True)
    elif c.take("color", "most", "of"):
        np = _noun_phrase(c, possessive=True)
        c.take("share") or c.take("have")
    else:
        raise GrammarError(f"cannot read what to find in {text!r}")
    if not c.done():
        raise GrammarError(f"cannot read {c.rest()!r} in {text!r}")
    if np.kind == "tower" and np.owner_kind:
        np.kind, np.owner_kind = np.owner_kind, None  # 'the block pile': the blocks
    np.count, np.most_common_color = 0, True
    return np


def _clause_tail(c: _Cursor, cmd: Command) -> None:
    """Particles, 'from/off X', destinations and trailing conditions after the object."""
    while not c.done():
        t = c.peek()
        if c.take("on", "top", "of", "each", "other") or c.take("on", "each", "other") \
                or c.take("in", "a", "vertical", "stack") or c.take("in", "a", "stack") or c.take("into", "a", "stack"):
            cmd.stack = True
        elif (order := _size_order(c)) is not None:
            _set_order(cmd, order)
        elif t == "from" and c.peek(1) in ("smallest", "largest", "the") and \
                (c.peek(1) in ("smallest", "largest") or c.peek(2) in ("smallest", "largest")):
            c.next()
            c.take("the")
            first = SIZES[c.next()]
            c.take("one")
            if not c.take("to"):
                raise GrammarError(f"cannot read 'from the {first}est' in {cmd.text!r}")
            c.take("the")
            c.next()
            c.take("one")
            _set_order(cmd, "ascending" if first == "small" else "descending")
        elif t == "in" and c.peek(1) is None and cmd.object.kind in ("drawer", "handle"):
            cmd.particles.append(c.next())  # 'slide the middle drawer (back) in': shut
        elif t in ORDINAL_ADVERBS and not (t == "next" and c.peek(1) == "to") or (t in ("in", "on") and c.peek(1) is None and cmd.verb != "place"):
            c.next()  # 'press the smallest button first', 'screw it in'

        elif c.take("with") and cmd.verb == "stack":
            # 'create a stack of cups with the red cup as its base'
            _set_destination(cmd, "on", _noun_phrase(c))
            if not (c.take("as", "its", "base") or c.take("as", "the", "base") or c.take("at", "the", "bottom")):
                raise GrammarError(f"expected 'with X as its base' in {cmd.text!r}")
        elif c.peek(0) == "on" and c.peek(1) == "top" and c.peek(2) != "of":
            c.take("on", "top")
            _set_destination(cmd, "on", NounPhrase(text="top", kind="tower"))
        elif t == "of" and cmd.object.kind == "liquid":
            c.next()  # 'the contents of the red cup'
            cmd.source = _noun_phrase(c)
        elif t == "by" and c.peek(1) in VERBS:
            c.next()
            manner = VERBS[c.next()]
            if manner in ("slide", "push") and cmd.verb in ("place", "move", "take", "cover"):
                cmd.verb = "slide"  # 'get the block onto the target by sliding it': a push, not a carry
            c.i = len(c.tokens)  # the rest of the manner ('the block in its direction') adds nothing
        elif c.take("in", "its", "direction") or c.take("towards", "it") or c.take("in", "place"):
            pass
        elif c.take("if", "it", "exists") or c.take("if", "there", "is", "one") or c.take("if", "present") \
                or c.take("if", "any") or c.take("if", "possible") or c.take("if", "they", "exist"):
            cmd.object.optional = True
        elif t == "if" and c.peek(1) in ("a", "an", "the"):
            # 'put the black cube on top if a black cube exists'
            c.next()
            cond = _noun_phrase(c)
            if not c.take("exists") or cond.kind not in (cmd.object.kind, "one"):
                raise GrammarError(f"cannot read the condition in {cmd.text!r}")
            cmd.object.optional = True
        elif t in ("from", "off", "out") and (c.peek(1) in DETERMINERS | {"of"} or c.peek(1) in KNOWN_NOUN_WORDS):
            c.next()
            c.take("of")
            cmd.source = _noun_phrase(c)
        elif c.take("on", "the", "side") or c.take("to", "the", "side") or c.take("on", "one", "side") \
                or c.take("aside") or c.take("beside", "it") or c.take("to", "one", "side"):
            _set_destination(cmd, "beside", None)
        elif t in ("next", "beside", "near", "by") and (t != "next" or c.peek(1) == "to"):
            c.next()
            c.take("to")
            _set_destination(cmd, "beside", _noun_phrase(c))
        elif c.take("until") or c.take("till") or c.take("so", "that") or c.take("so"):
            # 'until it is (sitting) on (top of) the X', 'so that it ends up on the X', 'until it covers the X'
            c.take("it")
            c.take("is")
            while c.peek() in POSTURES or c.peek() in ("sits", "lands", "ends", "up", "rests", "stands"):
                c.next()
            if c.peek() in ("open", "out", "shut", "closed") and c.peek(1) is None:
                cmd.particles.append(c.next())  # 'pull the handle until it is open'
                continue
            rel = "on" if c.take("cover") or c.take("covers") else ("to" if c.take("reaches") else _relation_word(c))
            if rel is None:
                raise GrammarError(f"cannot read 'until {c.rest()}' in {cmd.text!r}")
            _set_destination(cmd, rel, _noun_phrase(c))
        elif (rel := _relation_word(c)) is not None:
            # 'open the drawer and put the block inside': inside what was named before
            _set_destination(cmd, rel, NounPhrase(text="it", pronoun=True) if c.done()
                             else _noun_phrase(c, destination=True))
        elif t in PARTICLES:
            cmd.particles.append(c.next())
        else:
            raise GrammarError(f"cannot read {c.rest()!r} in {cmd.text!r}")


_SMALL = {"small", "smallest", "little", "littlest", "tiny", "tiniest"}
_LARGE = {"large", "largest", "big", "biggest", "huge"}
_ORDER_WORDS = _SMALL | _LARGE | {"from", "going", "to", "the", "in", "of", "by", "order", "size", "their", "its",
                                  "starting", "start", "with", "first", "last", "up", "one", "ascending", "increasing",
                                  "descending", "decreasing", "and", "then", "ending"}


def _size_order(c: _Cursor) -> str | None:
    """'in order of their size', 'from smallest to largest', 'by size, starting with the
    smallest', 'in increasing order of size' ...: 'ascending' or 'descending'; None (cursor
    unmoved) when the words there do not say an order by size."""
    start, words = c.i, []
    while c.peek() in _ORDER_WORDS:
        words.append(c.next())
    sized = [w for w in words if w in _SMALL | _LARGE | {"ascending", "increasing", "descending", "decreasing"}]
    if "size" not in words and not (len(sized) >= 2 or (sized and sized[0] in ("ascending", "increasing",
                                                                              "descending", "decreasing"))):
        c.i = start
        return None
    if words[-1] == "and":
        c.i -= 1
    directions = set()
    for k, segment in itertools.groupby(words, lambda w: w == "and"):
        segment = list(segment)
        sized_in = [w for w in segment if w in _SMALL | _LARGE | {"ascending", "increasing", "descending", "decreasing"}]
        if k or not (len(sized_in) >= 2 or set(sized_in) & {"ascending", "increasing", "descending", "decreasing"}):
            continue  # only a whole order ('from the smallest to the largest', 'ascending') says a direction
        directions.add(sized_in[0] in _SMALL | {"ascending", "increasing"})
    if len(directions) > 1:
        raise GrammarError(f"contradictory: {' '.join(words)!r} asks for both orders of size")
    first = next((w for w in words if w in _SMALL | _LARGE | {"ascending", "increasing", "descending", "decreasing"}),
                 "ascending")
    return "descending" if first in _LARGE | {"descending", "decreasing"} else "ascending"


def _set_order(cmd: Command, order: str) -> None:
    if cmd.object.by_size not in (None, order):
        raise GrammarError(f"contradictory: {cmd.text!r} asks for both orders of size")
    cmd.object.by_size = order


def _set_destination(cmd: Command, relation: str, np: NounPhrase | None) -> None:
    if cmd.destination is not None and np is not None and np.pronoun and cmd.relation in ("to", relation):
        cmd.relation = relation  # 'push the block towards the target until it is on it': the same target
        return
    if cmd.destination is not None and np is not None and cmd.destination.kind in ("rack", "holder") \
            and np.kind in ("slot", "well", "one") and not np.pronoun:
        # 'in the rack, in the middle slot': the slot of that rack
        np.kind, np.owner_kind = ("slot" if cmd.destination.kind == "rack" else "well"), cmd.destination.kind
        cmd.relation, cmd.destination = relation, np
        return
    if cmd.relation is not None and (cmd.relation, cmd.destination) != (relation, np):
        raise GrammarError(f"two destinations in {cmd.text!r}")
    cmd.relation, cmd.destination = relation, np


def _relation_word(c: _Cursor) -> str | None:
    """'on', 'onto', 'on top of', 'in', 'into', 'inside', 'to', 'towards', 'over' -> relation."""
    if c.take("over", "to") or c.take("across", "to") or c.take("up", "to") or c.take("in", "the", "direction", "of"):
        return "to"
    if c.take("on", "top", "of") or c.take("onto", "the", "top", "of") or c.take("on", "the", "top", "of") \
            or c.take("onto") or c.take("on", "to") or c.take("on") or c.take("over") or c.take("atop") \
            or c.take("upon") or c.take("around"):
        return "on"
    if c.take("into") or c.take("inside", "of") or c.take("inside") or c.take("in"):
        return "in"
    if c.take("towards") or c.take("toward") or c.take("to") or c.take("at"):
        return "to"
    return None


def _noun_phrase(c: _Cursor, possessive: bool = False, destination: bool = False, near: bool = False) -> NounPhrase:
    """A noun phrase; `possessive`: the owner in "the light's color" (no modifiers);
    `destination`: where something goes ('the jar next to the banana' is one phrase there);
    `near`: the object of a verb without a destination ('close the jar by the banana')."""
    start = c.i
    np = NounPhrase(text="")
    ordinal = None
    if c.peek() == "that" and c.peek(1) == "color":
        c.i += 2
        return NounPhrase(text="that color", kind="noted_color")  # the colour a 'find' clause found
    if c.peek() in ("it", "them", "this", "that"):
        c.next()
        np.pronoun = True
        np.count = 0 if c.tokens[c.i - 1] == "them" else None
        np.text = c.tokens[c.i - 1]
        return np
    det = c.peek()
    if det in DETERMINERS:
        c.next()
        if det in ("a", "an", "any", "some"):
            np.indefinite = True
        elif det in ("all", "every", "each"):
            np.count = 0
            c.take("the")
    if c.take("other") or c.take("remaining") or c.take("rest", "of", "the"):
        np.other = True
        np.count = 0
    if c.peek() in COUNTS or (c.peek() or "").isdigit():
        word = c.next()
        np.count = int(word) if word.isdigit() else COUNTS[word]
        if np.count < 1:
            raise GrammarError(f"cannot act on {word} objects")
        c.take("of")
        c.take("the")
    while True:
        t = c.peek()
        if t is None:
            break
        if color_word(t):
            np.colors.append(color_word(c.next()))
        elif t in PLACEMENTS:
            np.placements.append(PLACEMENTS[c.next()])
        elif t in SIZES:
            np.sizes.append(SIZES[c.next()])
        elif t in SIDES:
            np.sides.append(SIDES[c.next()])
        elif t in ("most", "more") and c.peek(1) in PLACEMENTS | SIDES:
            c.next()
        elif t in ("next", "second") and c.peek(1) in SIZES:
            c.next()  # 'the next smallest', 'the second largest'
            np.size_rank = 1
        elif t in ORDINALS and np.kind is None and _noun_after(c, 1):
            ordinal = ORDINALS[c.next()]  # 'the second drawer from the top'
        elif t == "open" and _noun_after(c, 1):
            c.next()
            np.state = "open"  # 'the open (middle) drawer'
        elif t in ("sized", "size") and np.sizes:
            c.next()  # 'the medium-sized one'
        elif t == "sized" and np.placements and np.placements[-1] == "middle":
            c.next()  # 'the middle-sized one'
            np.placements.pop()
            np.sizes.append("medium")
        elif t == "of" and np.kind is None and (np.sides or np.placements):
            c.next()  # 'the left of the rack': its left slot
            c.take("the")
            owner = _noun_phrase(c, possessive=True)
            np.kind, np.owner_kind = "slot", owner.kind
            break
        elif t == "one" and np.kind is None:
            c.next()
            np.kind = "one"
            break
        elif t == "color" and np.colors:
            c.next()  # 'the red colored button'
        elif t in (None, "if", "first", "then") or (t in (",", ";") and np.sizes):
            break
        else:
            n = noun_for_word(t)
            if n is None:
                word = t if t not in (",", ";") else "nothing"
                raise GrammarError(f"unknown object {word!r} in {' '.join(c.tokens)!r}")
            c.next()
            np.kind = n.kind
            if t.endswith("s") and t != n.kind and t[:-1] in n.words and np.count is None and not np.indefinite:
                np.count = 0  # a plural noun: all of them
            # 'drawer handle', 'grill top': the last noun names the thing
            while noun_for_word(c.peek() or "") is not None and c.peek() not in ("side",):
                n = noun_for_word(c.next())
                np.owner_kind, np.kind = np.kind, n.kind
            if np.owner_kind == np.kind:
                np.owner_kind = None  # 'the wine bottle'
            if c.peek() == "'s" and _noun_after(c, 1):
                c.next()  # "the cabinet's middle drawer", "the middle drawer's handle"
                owner = dataclasses.replace(np, placements=list(np.placements), colors=list(np.colors))
                part = _noun_phrase(c, possessive=True)
                if not _own(part, owner):
                    raise GrammarError(f"cannot read {owner.text or owner.kind!r}'s {part.kind} in {' '.join(c.tokens)!r}")
                np = part
            break
    if np.kind is None and (np.sizes or np.colors):
        np.kind = "one"  # 'then the largest': the kind carries over
    if ordinal is not None:
        if not (c.take("from", "the") and c.peek() in ("top", "bottom", "left", "right")):
            raise GrammarError(f"the {ordinal}th from where, in {' '.join(c.tokens)!r}?")
        np.rank = (c.next(), ordinal)
    if np.kind is None:
        got = c.peek() or "the end of the instruction"
        raise GrammarError(f"expected an object after {' '.join(c.tokens[start:c.i]) or 'the verb'!r}, got {got!r}")
    if not possessive:
        _post_modifiers(c, np, destination or near)
    np.text = " ".join(c.tokens[start:c.i])
    return np


def _post_modifiers(c: _Cursor, np: NounPhrase, destination: bool = False) -> None:
    while True:
        if c.take("of", "wine"):
            pass  # 'the bottle of wine'
        elif c.take("that", "is", "open") or c.take("which", "is", "open"):
            np.state = "open"
        elif any(c.take(*w) for w in (("that", "is", "on"), ("which", "is", "on"), ("that", "is", "sitting", "on"),
                                      ("sitting", "on"), ("lying", "on"), ("that", "sits", "on"), ("that", "lies", "on"),
                                      ("that", "is", "lying", "on"), ("resting", "on"))):
            np.resting_on = _noun_phrase(c)  # 'the steak that is on the grill'
        elif c.peek() in ("that", "which") and c.peek(1) == "is" and \
                _is_attribute(c.peek(4) if c.peek(2) == "in" and c.peek(3) == "the" else c.peek(2)):
            # 'the jar that is maroon', 'the drawer that is in the middle'
            c.i += 2
            c.take("in", "the")
            _attribute(c, np)
        elif c.peek() in ("of", "'s") and c.peek(1) not in ("that", "the", "wine") | COUNTS.keys() \
                or (c.peek() == "of" and c.peek(1) in ("the",) | COUNTS.keys() and _owner_follows(c)):
            start = c.i
            c.next()
            c.take("the")
            owner = _noun_phrase(c, possessive=True)
            if not _own(np, owner):
                c.i = start
                return
        elif np.kind == "slot" and c.take("of"):
            c.take("the")
            np.owner_kind = _noun_phrase(c, possessive=True).kind
        elif c.take("whose", "color", "is", "the", "most", "common", "among") \
                or c.take("whose", "color", "is", "the", "most", "common", "of"):
            ref = _noun_phrase(c, possessive=True)
            ref.count, ref.most_common_color = 0, True
            np.same_color_as = ref
        elif c.take("of", "that", "color") or c.take("that", "matches", "that", "color") \
                or c.take("matching", "that", "color"):
            np.same_color_as = NounPhrase(text="that color", kind="noted_color")
        elif any(c.take(rel, verb, *near) for rel in ("that", "which") for verb in ("is", "sits", "stands")
                 for near in (("next", "to"), ("nearest", "to"), ("closest", "to"), ("closer", "to"), ("near",),
                              ("by",), ("beside",), ("nearest",), ("closest",))):
            np.closer_to = _noun_phrase(c)  # 'the jar that is next to the banana': the nearer one
        elif destination and (c.take("next", "to") or c.take("that", "is", "nearest", "to")
                              or c.take("that", "is", "closest", "to") or c.take("that", "is", "next", "to")
                              or c.take("beside") or c.take("near") or (c.peek(1) == "the" and c.take("by"))
                              or c.take("that", "is", "near")
                              or c.take("that", "is", "by") or c.take("that", "is", "beside")):
            np.closer_to = _noun_phrase(c)
        elif c.take("matching", "the", "color", "of") or c.take("that", "matches", "the", "color", "of") \
                or c.take("with", "the", "color", "of") or c.take("in", "the", "color", "of") \
                or c.take("which", "has", "the", "same", "color", "as") or c.take("that", "has", "the", "same", "color", "as") \
                or c.take("which", "is", "the", "same", "color", "as") or c.take("whose", "color", "is", "the", "same", "as") \
                or c.take("color", "like") or c.take("that", "is", "color", "like") or c.take("color", "the", "same", "as") \
                or c.take("that", "shares") or c.take("which", "shares") or c.take("sharing") \
                or c.take("that", "is", "the", "same", "color", "as"):
            np.same_color_as = _noun_phrase(c, possessive=True)
            c.take("'s", "color") or c.take("'s")
        elif c.take("with", "the", "same", "color", "as") or c.take("of", "the", "same", "color", "as") \
                or c.take("in", "the", "same", "color", "as") or c.take("that", "is", "the", "same", "color", "as") \
                or c.take("whose", "color", "matches") or c.take("that", "matches") or c.take("matching") \
                or c.take("which", "matches") or c.take("the", "same", "color", "as"):
            np.same_color_as = _noun_phrase(c, possessive=True)
            c.take("'s", "color") or c.take("'s")
        elif any(c.take(w, "the", "most", "common", "color") for w in ("of", "with", "in")):
            np.most_common_color = True
        elif any(c.take(w, "to") for w in ("closer", "closest", "nearer", "nearest")) \
                or c.take("closest") or c.take("nearest"):
            np.closer_to = _noun_phrase(c)
        elif (ref := _possessive_color(c)) is not None:
            np.same_color_as = ref
        else:
            return


ORDINALS = {"first": 1, "second": 2, "third": 3, "2nd": 2, "3rd": 3}


def _noun_after(c: _Cursor, k: int) -> bool:
    """Whether a noun follows c.peek(k), past colour, placement, size and side words."""
    while _is_attribute(c.peek(k)):
        k += 1
    return noun_for_word(c.peek(k) or "") is not None


def _is_attribute(t: str | None) -> bool:
    return t is not None and (t in PLACEMENTS or t in SIZES or t in SIDES or color_word(t) is not None)


def _attribute(c: _Cursor, np: NounPhrase) -> bool:
    """A colour, placement, size or side word after 'that is': added to np."""
    t = c.peek()
    for table, values in ((PLACEMENTS, np.placements), (SIZES, np.sizes), (SIDES, np.sides)):
        if t in table:
            values.append(table[c.next()])
            return True
    if t is not None and color_word(t):
        np.colors.append(color_word(c.next()))
        return True
    return False


def _owner_follows(c: _Cursor) -> bool:
    """Whether 'of the X' after a noun phrase names its owner (a known noun follows)."""
    j = c.i + 1
    while j < len(c.tokens) and (c.tokens[j] in DETERMINERS | COUNTS.keys() or color_word(c.tokens[j])
                                 or c.tokens[j] in PLACEMENTS or c.tokens[j] in SIZES or c.tokens[j] in SIDES):
        j += 1
    return j < len(c.tokens) and noun_for_word(c.tokens[j]) is not None


def _own(np: NounPhrase, owner: NounPhrase) -> bool:
    """Fold an owner ('of the cabinet', "the middle drawer's") into np; False when the
    ownership means nothing the planner knows."""
    if np.kind in ("one", owner.kind):
        np.kind = owner.kind  # 'the middle one of the drawers'
        np.colors += owner.colors
        return True
    if np.kind in ("drawer", "handle") and owner.kind == "cabinet":
        return True  # every drawer is the cabinet's
    if np.kind == "handle" and owner.kind == "drawer":
        np.placements += owner.placements  # 'the handle of the middle drawer'
        return True
    if np.kind == "lid" and owner.kind == "jar":
        np.colors += owner.colors  # 'the lid of the red jar': as 'the red jar lid'
        np.owner_kind = "jar"
        return True
    if np.kind in ("slot", "one", "target") and owner.kind == "rack":
        np.kind, np.owner_kind = "slot", "rack"
        return True
    return False


def _possessive_color(c: _Cursor) -> NounPhrase | None:
    """"that has the light's color", "with the light's color", "of the light's color"; the
    cursor stays put when the words do not read so ('cover X with the block')."""
    start = c.i
    if c.take("that", "has") or c.take("which", "has") or c.take("with") or c.take("of") or c.take("in"):
        try:
            ref = _noun_phrase(c, possessive=True)
        except GrammarError:
            ref = None
        if ref is not None and c.take("'s", "color"):
            return ref
    c.i = start
    return None
