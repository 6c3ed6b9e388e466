"""The robot's brain, in reading order: information space (`information`), context
(`context`), attention space (`attention`), trust (`trust`), what the robot does when it hears
(`hearing`: utterance -> facts -> context -> trust -> shaped Q), the strategic decision engine
(`manager`), the tabular learners (`learner`: workers per option and flat agents), and the two
trainers (`batched`: many runs at once for benchmarks; `env_trainer`: one robot through the
PettingZoo env with informants speaking and the extractor grounding)."""

from sar_pz.robot.attention import AttentionSpace
from sar_pz.robot.context import Context
from sar_pz.robot.information import InformationSpace
from sar_pz.robot.learner import ARMS, Arm, Hyperparameters, TabularLearner, epsilon_schedule

__all__ = ["ARMS", "Arm", "AttentionSpace", "Context", "Hyperparameters", "InformationSpace", "TabularLearner",
           "epsilon_schedule"]
