"""The theory quiz of the built-in course "Shotcrete nozzleman — basic": a final test of 15
questions drawn from 20, 75 % to pass, and a practice test of 10 drawn from 14 others.

Pure data. Each question has four options, exactly one right, a topic (what a student who gets
it wrong is told to revise; the answer never is) and an explanation for the instructors. The
practice questions ask about the same topics as the final ones but are never on the final
test. The content follows what the training centres teach, from EFNARC's
*European Specification for Sprayed Concrete* (1996) and *Nozzleman certification* guidance,
ACI 506R-16 *Guide to Shotcrete*, and the Norwegian Concrete Association's *Publication 7:
Sprayed Concrete for Rock Support* (2011).
"""

from __future__ import annotations

from dataclasses import dataclass

QUIZ_KEY = "nozzleman-basic-theory"
QUIZ_TITLE = "Shotcrete nozzleman — basic: theory"
QUIZ_DESCRIPTION = ("Questions on technique, materials, the machine and safety. The final test draws 15 of "
                    "them for you and needs 75 %; practise first on questions of the same topics.")
PASS_MARK_PCT = 75
FINAL_QUESTION_COUNT = 15
PRACTICE_QUESTION_COUNT = 10

NOZZLE = "Nozzle distance and angle"
PATTERN = "Spraying order and nozzle movement"
REBOUND = "Rebound and overspray"
ACCELERATOR = "Accelerator and layer thickness"
MACHINE = "Start-up, shutdown and air"
SURFACE = "Preparing the rock"
THICKNESS = "Checking the thickness"
SAFETY = "Safety"


@dataclass(frozen=True)
class QuizQuestion:
    text: str
    options: tuple[str, str, str, str]
    correct: int          # index into options
    explanation: str
    topic: str
    practice: bool = False    # in the practice pool, never on the final test


QUESTIONS: tuple[QuizQuestion, ...] = (
    QuizQuestion("How far from the rock should the nozzle be when spraying wet-mix with a robot?",
                 ("0.3 to 0.5 m", "1 to 2 m", "3 to 4 m", "As far as the jet reaches"), 1,
                 "At 1–2 m the jet has the speed to compact the concrete without blasting it off; closer "
                 "raises rebound, farther lets the jet spread and lose speed.", NOZZLE),
    QuizQuestion("At what angle should the jet meet the surface?",
                 ("Perpendicular to it", "At 45° to it", "Grazing it, almost parallel", "The angle does not matter"), 0,
                 "A perpendicular jet compacts best and rebounds least; more than about 20° off perpendicular "
                 "clearly raises rebound.", NOZZLE),
    QuizQuestion("In which order do you spray a wall?",
                 ("From the crown down to the wall foot", "From the wall foot upwards", "In random patches",
                  "The middle first, then the edges"), 1,
                 "Bottom-up: each pass rests on the one below, and rebound falls to the floor instead of "
                 "being buried in the fresh layer.", PATTERN),
    QuizQuestion("What is rebound?",
                 ("Concrete that bounces off the surface and falls to the floor",
                  "Concrete that sags and falls off after it stuck",
                  "The recoil of the nozzle when the pump starts",
                  "Concrete sprayed outside the area to be lined"), 0,
                 "Rebound is the coarse material that does not stick; it is waste and must not be sprayed "
                 "back into the lining.", REBOUND),
    QuizQuestion("With good technique, about how much wet-mix rebounds from a wall?",
                 ("Less than 1 %", "5 to 15 %", "30 to 50 %", "Over 60 %"), 1,
                 "5–15 % on walls with a skilled nozzleman; typical walls 15–30 %, overhead 25–50 %.", REBOUND),
    QuizQuestion("Where is rebound highest?",
                 ("On a vertical wall", "Overhead, in the crown", "On the invert", "It is the same everywhere"), 1,
                 "Overhead the concrete works against gravity, so rebound is higher than on a wall.", REBOUND),
    QuizQuestion("Why is accelerator added at the nozzle?",
                 ("To make the concrete flow through the hose", "To make it stiffen within seconds so that it holds",
                  "To cool the concrete", "To make the jet wider"), 1,
                 "The accelerator sets the concrete quickly, so thicker layers hold on walls and overhead.", ACCELERATOR),
    QuizQuestion("What is a usual dosage of alkali-free accelerator?",
                 ("0.1 to 0.5 % of the cement mass", "3 to 8 % of the cement mass", "15 to 25 % of the cement mass",
                  "Half the cement mass"), 1,
                 "Typically 3–8 %; too little and layers sag, too much and long-term strength suffers.", ACCELERATOR),
    QuizQuestion("In which order do you start the spraying systems?",
                 ("Concrete, accelerator, air", "Accelerator, concrete, air", "Air, accelerator, concrete",
                  "All three at once, always"), 2,
                 "Air first so the nozzle is open, then the accelerator, then the concrete: concrete never "
                 "reaches the nozzle without air and accelerator.", MACHINE),
    QuizQuestion("In which order do you shut them down?",
                 ("Air, accelerator, concrete", "Concrete, accelerator, air", "Accelerator, air, concrete",
                  "It does not matter"), 1,
                 "The reverse of start-up: stop the concrete, then the accelerator, and let the air blow the "
                 "nozzle clean last.", MACHINE),
    QuizQuestion("Why wash the rock before spraying?",
                 ("To cool the rock", "To remove dust and loose rock so that the concrete bonds",
                  "To make the rock softer", "Washing is only for appearance"), 1,
                 "Dust, rock flour and loose scale stop the concrete from bonding; wash them off with water and air.", SURFACE),
    QuizQuestion("How does rebound change once a layer has started to build up?",
                 ("It rises", "It falls: fresh concrete catches the jet better than bare rock",
                  "It stays the same", "Rebound only happens on fresh concrete"), 1,
                 "The first layer on bare rock rebounds most; once a cushion of fresh concrete has formed, "
                 "rebound drops.", REBOUND),
    QuizQuestion("What happens if you spray too thick a layer overhead in one pass?",
                 ("It sets faster", "It sags and falls off", "It becomes stronger", "Nothing: thickness does not matter"), 1,
                 "Beyond its sag limit the fresh layer falls out; build thickness in layers, with enough accelerator.", ACCELERATOR),
    QuizQuestion("How do you treat corners and hollows in the rock?",
                 ("Spray them last", "Fill them first", "Leave them empty", "Spray them from far away"), 1,
                 "Fill corners and over-break hollows first so that the final layer lies even; otherwise they "
                 "trap rebound and stay thin.", PATTERN),
    QuizQuestion("What is overspray?",
                 ("Concrete that lands outside the area to be lined or above the target thickness",
                  "Concrete that rebounds", "Concrete that stays in the hose", "The mist around the nozzle"), 0,
                 "Overspray is concrete placed where it is not needed: wasted material and weight.", REBOUND),
    QuizQuestion("How should the nozzle move across the surface?",
                 ("In one fixed spot until it is thick enough", "In overlapping passes with a small circular motion",
                  "In fast random jumps", "Only up and down"), 1,
                 "Overlapping passes with a small circular (oscillating) motion give an even layer.", PATTERN),
    QuizQuestion("Where must nobody stand while and after spraying?",
                 ("Behind the machine", "Under unsupported ground or freshly sprayed concrete",
                  "Next to the pump", "In the control cabin"), 1,
                 "Fresh shotcrete has little strength; never stand under unsupported or newly sprayed rock.", SAFETY),
    QuizQuestion("Compared with wet-mix, dry-mix shotcrete rebounds…",
                 ("less", "about the same", "more: wet-mix cuts rebound two to four times", "not at all"), 2,
                 "Dry-mix rebound is much higher; wet-mix cuts it two to four times.", REBOUND),
    QuizQuestion("What does too low a nozzle air pressure do?",
                 ("The jet loses speed, compaction and bond suffer", "Rebound falls to zero",
                  "The accelerator works better", "Nothing"), 0,
                 "Without enough air the jet is slow and poorly compacted; too much air raises rebound. Work "
                 "at the machine's working pressure.", MACHINE),
    QuizQuestion("How do you check the thickness of the lining while spraying?",
                 ("By guessing from the time sprayed", "With depth gauges, probes or a scan against the target",
                  "By the colour of the concrete", "Thickness is only checked the next day"), 1,
                 "Depth gauges, probing or scanning tell you where the lining is thin while it can still be fixed.", THICKNESS),

    # The practice pool: the same topics, other questions.
    QuizQuestion("What happens to rebound when the nozzle is held much closer to the rock than it should be?",
                 ("It falls to almost nothing", "It rises: the jet blasts fresh concrete back off the surface",
                  "It stays the same", "Only the surface finish changes"), 1,
                 "Too close, the jet's impact throws the fresh material off again; too far, it loses the "
                 "speed to compact. Hold the working distance.", NOZZLE, practice=True),
    QuizQuestion("A spot cannot be reached at a right angle from where the robot stands. What do you do?",
                 ("Spray it at a grazing angle from where you are", "Spray it from further away",
                  "Move the boom or the carrier until the jet can meet it square", "Leave it unsprayed"), 2,
                 "Reposition rather than spray at a grazing angle: grazing jets rebound and leave shadows "
                 "behind rock edges.", NOZZLE, practice=True),
    QuizQuestion("Spraying a tunnel profile, where do you finish?",
                 ("At the crown, after both walls have been built up from the bottom",
                  "At the wall foot", "At the face", "Wherever you happen to stop"), 0,
                 "Walls from the bottom up, then the crown last: each layer is carried by the one below.",
                 PATTERN, practice=True),
    QuizQuestion("Rebound has collected at the wall foot. What do you do before spraying there?",
                 ("Spray over it to bury it", "Remove it, then spray onto clean rock",
                  "Wet it and spray over it", "Leave it: it adds thickness"), 1,
                 "Rebound is loose, poorly bonded material; sprayed over, it leaves a weak, hollow zone "
                 "in the lining.", REBOUND, practice=True),
    QuizQuestion("Rebound is suddenly much higher than usual. What does it tell you?",
                 ("Nothing: rebound varies at random", "The concrete is too strong",
                  "Something in the technique or the machine is off: distance, angle, air or accelerator",
                  "The lining is finished"), 2,
                 "High rebound is the nozzleman's first warning: check the distance, the angle, the air "
                 "and the accelerator before going on.", REBOUND, practice=True),
    QuizQuestion("What happens on the wall with too little accelerator?",
                 ("Thicker layers sag and fall off", "The concrete sets too fast in the hose",
                  "Rebound falls to zero", "Nothing: accelerator only matters overhead"), 0,
                 "Without enough accelerator the fresh concrete cannot carry its own weight beyond a thin "
                 "layer.", ACCELERATOR, practice=True),
    QuizQuestion("Why not simply add more and more accelerator?",
                 ("It makes the concrete flow better", "It lowers the concrete's final strength and costs more",
                  "It reduces dust", "There is no reason not to"), 1,
                 "An overdose of accelerator lowers the long-term strength and wastes an expensive product; "
                 "dose to what the layer needs.", ACCELERATOR, practice=True),
    QuizQuestion("What does too much nozzle air do?",
                 ("Nothing", "It compacts the concrete better and better",
                  "It raises rebound and dust", "It slows the setting"), 2,
                 "Excess air scatters the jet: more rebound and dust, and no better compaction.",
                 MACHINE, practice=True),
    QuizQuestion("At the end of a shift, what do you do with the nozzle and the hose?",
                 ("Leave them until tomorrow", "Clean them out before the concrete sets in them",
                  "Cover them with a cloth", "Only clean them once a week"), 1,
                 "Concrete left in the hose or nozzle sets and blocks them; clean out after spraying.",
                 MACHINE, practice=True),
    QuizQuestion("There is loose rock on the surface to be sprayed. What comes first?",
                 ("Spray over it: the concrete will hold it", "Scale it down, then wash the surface",
                  "Wet it and spray", "Spray a thicker layer there"), 1,
                 "Loose rock is scaled off first: concrete on loose rock falls with it.",
                 SURFACE, practice=True),
    QuizQuestion("Water is running out of the rock where you must spray. What helps the concrete bond?",
                 ("Spraying more accelerator only", "Spraying from further away",
                  "Leading the water away first, with drains or strips, then spraying", "Spraying faster"), 2,
                 "Running water washes out fresh concrete; drain it away so that the lining can bond.",
                 SURFACE, practice=True),
    QuizQuestion("Why is a lining thinner than its design a problem?",
                 ("It is not: thinner is cheaper", "It may not carry the load it was designed for",
                  "It dries too fast", "It only looks worse"), 1,
                 "The design thickness is what supports the rock; a thin lining is a weak one.",
                 THICKNESS, practice=True),
    QuizQuestion("What does spraying far above the target thickness cost?",
                 ("Nothing: more is always safer", "Concrete, time and weight, and thick layers may fall out",
                  "Only the look of the surface", "It makes the lining weaker everywhere"), 1,
                 "Overspray wastes material and time, and an over-thick fresh layer may sag off.",
                 THICKNESS, practice=True),
    QuizQuestion("What protection does the nozzleman wear while spraying?",
                 ("None inside the cabin or out", "Only a helmet",
                  "Helmet, eye and respiratory protection, gloves and hearing protection when outside the cabin",
                  "Only gloves"), 2,
                 "Accelerator is caustic and the jet throws dust and grit: protect eyes, lungs, skin and "
                 "hearing.", SAFETY, practice=True),
)
