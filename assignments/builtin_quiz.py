"""The theory quiz of the built-in course "Shotcrete nozzleman — basic": 20 questions, 75 %.

Pure data. Each question has four options, exactly one right, and an explanation shown after
the quiz is submitted. The content follows what the training centres teach, from EFNARC's
*European Specification for Sprayed Concrete* (1996) and *Nozzleman certification* guidance,
ACI 506R-16 *Guide to Shotcrete*, and the Norwegian Concrete Association's *Publication 7:
Sprayed Concrete for Rock Support* (2011).
"""

from __future__ import annotations

from dataclasses import dataclass

QUIZ_KEY = "nozzleman-basic-theory"
QUIZ_TITLE = "Shotcrete nozzleman — basic: theory"
QUIZ_DESCRIPTION = "Twenty questions on technique, materials, the machine and safety. You need 75 % to pass."
PASS_MARK_PCT = 75


@dataclass(frozen=True)
class QuizQuestion:
    text: str
    options: tuple[str, str, str, str]
    correct: int          # index into options
    explanation: str


QUESTIONS: tuple[QuizQuestion, ...] = (
    QuizQuestion("How far from the rock should the nozzle be when spraying wet-mix with a robot?",
                 ("0.3 to 0.5 m", "1 to 2 m", "3 to 4 m", "As far as the jet reaches"), 1,
                 "At 1–2 m the jet has the speed to compact the concrete without blasting it off; closer "
                 "raises rebound, farther lets the jet spread and lose speed."),
    QuizQuestion("At what angle should the jet meet the surface?",
                 ("Perpendicular to it", "At 45° to it", "Grazing it, almost parallel", "The angle does not matter"), 0,
                 "A perpendicular jet compacts best and rebounds least; more than about 20° off perpendicular "
                 "clearly raises rebound."),
    QuizQuestion("In which order do you spray a wall?",
                 ("From the crown down to the wall foot", "From the wall foot upwards", "In random patches",
                  "The middle first, then the edges"), 1,
                 "Bottom-up: each pass rests on the one below, and rebound falls to the floor instead of "
                 "being buried in the fresh layer."),
    QuizQuestion("What is rebound?",
                 ("Concrete that bounces off the surface and falls to the floor",
                  "Concrete that sags and falls off after it stuck",
                  "The recoil of the nozzle when the pump starts",
                  "Concrete sprayed outside the area to be lined"), 0,
                 "Rebound is the coarse material that does not stick; it is waste and must not be sprayed "
                 "back into the lining."),
    QuizQuestion("With good technique, about how much wet-mix rebounds from a wall?",
                 ("Less than 1 %", "5 to 15 %", "30 to 50 %", "Over 60 %"), 1,
                 "5–15 % on walls with a skilled nozzleman; typical walls 15–30 %, overhead 25–50 %."),
    QuizQuestion("Where is rebound highest?",
                 ("On a vertical wall", "Overhead, in the crown", "On the invert", "It is the same everywhere"), 1,
                 "Overhead the concrete works against gravity, so rebound is higher than on a wall."),
    QuizQuestion("Why is accelerator added at the nozzle?",
                 ("To make the concrete flow through the hose", "To make it stiffen within seconds so that it holds",
                  "To cool the concrete", "To make the jet wider"), 1,
                 "The accelerator sets the concrete quickly, so thicker layers hold on walls and overhead."),
    QuizQuestion("What is a usual dosage of alkali-free accelerator?",
                 ("0.1 to 0.5 % of the cement mass", "3 to 8 % of the cement mass", "15 to 25 % of the cement mass",
                  "Half the cement mass"), 1,
                 "Typically 3–8 %; too little and layers sag, too much and long-term strength suffers."),
    QuizQuestion("In which order do you start the spraying systems?",
                 ("Concrete, accelerator, air", "Accelerator, concrete, air", "Air, accelerator, concrete",
                  "All three at once, always"), 2,
                 "Air first so the nozzle is open, then the accelerator, then the concrete: concrete never "
                 "reaches the nozzle without air and accelerator."),
    QuizQuestion("In which order do you shut them down?",
                 ("Air, accelerator, concrete", "Concrete, accelerator, air", "Accelerator, air, concrete",
                  "It does not matter"), 1,
                 "The reverse of start-up: stop the concrete, then the accelerator, and let the air blow the "
                 "nozzle clean last."),
    QuizQuestion("Why wash the rock before spraying?",
                 ("To cool the rock", "To remove dust and loose rock so that the concrete bonds",
                  "To make the rock softer", "Washing is only for appearance"), 1,
                 "Dust, rock flour and loose scale stop the concrete from bonding; wash them off with water and air."),
    QuizQuestion("How does rebound change once a layer has started to build up?",
                 ("It rises", "It falls: fresh concrete catches the jet better than bare rock",
                  "It stays the same", "Rebound only happens on fresh concrete"), 1,
                 "The first layer on bare rock rebounds most; once a cushion of fresh concrete has formed, "
                 "rebound drops."),
    QuizQuestion("What happens if you spray too thick a layer overhead in one pass?",
                 ("It sets faster", "It sags and falls off", "It becomes stronger", "Nothing: thickness does not matter"), 1,
                 "Beyond its sag limit the fresh layer falls out; build thickness in layers, with enough accelerator."),
    QuizQuestion("How do you treat corners and hollows in the rock?",
                 ("Spray them last", "Fill them first", "Leave them empty", "Spray them from far away"), 1,
                 "Fill corners and over-break hollows first so that the final layer lies even; otherwise they "
                 "trap rebound and stay thin."),
    QuizQuestion("What is overspray?",
                 ("Concrete that lands outside the area to be lined or above the target thickness",
                  "Concrete that rebounds", "Concrete that stays in the hose", "The mist around the nozzle"), 0,
                 "Overspray is concrete placed where it is not needed: wasted material and weight."),
    QuizQuestion("How should the nozzle move across the surface?",
                 ("In one fixed spot until it is thick enough", "In overlapping passes with a small circular motion",
                  "In fast random jumps", "Only up and down"), 1,
                 "Overlapping passes with a small circular (oscillating) motion give an even layer."),
    QuizQuestion("Where must nobody stand while and after spraying?",
                 ("Behind the machine", "Under unsupported ground or freshly sprayed concrete",
                  "Next to the pump", "In the control cabin"), 1,
                 "Fresh shotcrete has little strength; never stand under unsupported or newly sprayed rock."),
    QuizQuestion("Compared with wet-mix, dry-mix shotcrete rebounds…",
                 ("less", "about the same", "more: wet-mix cuts rebound two to four times", "not at all"), 2,
                 "Dry-mix rebound is much higher; wet-mix cuts it two to four times."),
    QuizQuestion("What does too low a nozzle air pressure do?",
                 ("The jet loses speed, compaction and bond suffer", "Rebound falls to zero",
                  "The accelerator works better", "Nothing"), 0,
                 "Without enough air the jet is slow and poorly compacted; too much air raises rebound. Work "
                 "at the machine's working pressure."),
    QuizQuestion("How do you check the thickness of the lining while spraying?",
                 ("By guessing from the time sprayed", "With depth gauges, probes or a scan against the target",
                  "By the colour of the concrete", "Thickness is only checked the next day"), 1,
                 "Depth gauges, probing or scanning tell you where the lining is thin while it can still be fixed."),
)
