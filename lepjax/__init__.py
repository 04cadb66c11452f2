"""lepjax: "Learning to Explore in Motion and Interaction Tasks" (Bogdanovic & Righetti 2019) in JAX + MJX."""
from lepjax import _config  # noqa: F401  (must run before jax is used)

__version__ = "0.1.0"
