"""Social-STGCNN (Mohamed et al., CVPR 2020), the authors' released checkpoints run as a
forecaster: :func:`load_social_stgcnn` and :class:`SocialStgcnnForecaster`."""

from predictor.social_stgcnn.forecaster import SocialStgcnnForecaster, load_social_stgcnn
from predictor.social_stgcnn.graph import scene_graph
from predictor.social_stgcnn.model import SocialStgcnn

__all__ = ["SocialStgcnn", "SocialStgcnnForecaster", "load_social_stgcnn", "scene_graph"]
