"""Colored (1/f^beta) action noise; beta = 1 is pink (Eberhard et al. 2023, "Pink noise is all you need").

At every reset one sequence per action dimension, of the static length ``episode_length``, is drawn
in the frequency domain (Timmer & Koenig 1995, "On generating power law noise", A&A 300: 707-710):
Fourier coefficient j has independent N(0, s_j^2) real and imaginary parts, s_j^2 = f_j^-beta,
f_j = j / n (f_0 := 1 / n, the lowest resolved frequency, as ``colorednoise``'s default fmin); the DC
(and, for even n, Nyquist) coefficient is real with doubled variance; an inverse real FFT gives the
sequence. It is divided by its exact expected standard deviation, so every element is N(0, 1) (the
``colorednoise`` code that Eberhard et al.'s ``pink-noise-rl`` uses leaves the DC term out of that
normalisation, a few percent), and multiplied by sigma. ``sample`` returns element t. The sequence is
periodic (inverse FFT), so a step t >= episode_length wraps to t mod episode_length instead of
drawing a new sequence as ``pink-noise-rl`` does.
"""
import jax
import jax.numpy as jnp
import numpy as np

from lepjax.exploration import params as P
from lepjax.exploration.base import NoiseProcess
from lepjax.exploration.params import DEFAULT_SIGMA
from lepjax.pytree import pytree_dataclass
from lepjax.validation import concrete, keyword_checked, positive_int

# Pink noise, the exponent Eberhard et al. 2023 recommend as the default.
PINK_BETA = 1.0
FIELDS = {"sigma": (DEFAULT_SIGMA, dict(low=0.0)), "beta": (PINK_BETA, dict(low=0.0))}  # field: (default, bounds)


@pytree_dataclass
class ColoredParams:
    """Each () or (action_size,) float32: sigma, std in action units (>= 0); beta, exponent (>= 0)."""

    sigma: jax.Array
    beta: jax.Array


@pytree_dataclass
class ColoredState:
    """sequence: (episode_length, action_size) float32, this episode's unit-variance noise."""

    sequence: jax.Array


make_params, check_params = P.param_functions(ColoredParams, "colored", FIELDS)


def draw_sequence(key, beta, length: int, action_size: int) -> jax.Array:
    """(length, action_size) float32 Gaussian sequences, power spectrum ~ f^-beta, unit variance.

    beta: () or (action_size,) exponent(s).
    """
    freqs = np.fft.rfftfreq(length)  # cycles per step, (length // 2 + 1,)
    freqs[0] = 1.0 / length
    power = jnp.asarray(freqs, jnp.float32)[:, None] ** (-jnp.asarray(beta))  # s_j^2, (n_freq, 1 or A)
    k_re, k_im = jax.random.split(key)
    shape = (freqs.size, action_size)
    re = jax.random.normal(k_re, shape, jnp.float32)
    im = jax.random.normal(k_im, shape, jnp.float32)
    # Real-valued coefficients: DC always, Nyquist when length is even; var 2 s_j^2 like |complex|^2.
    real_only = np.zeros((freqs.size, 1), bool)
    real_only[0] = True
    if length % 2 == 0:
        real_only[-1] = True
    re = jnp.where(real_only, np.sqrt(2.0) * re, re)
    im = jnp.where(real_only, 0.0, im)
    coeffs = jnp.sqrt(power) * (re + 1j * im)
    # Var(y_t) = (1/n^2) sum_j m_j E|X_j|^2, E|X_j|^2 = 2 s_j^2, m_j = 1 for real-only, 2 otherwise.
    multiplicity = np.where(real_only, 1.0, 2.0)
    variance = jnp.sum(multiplicity * 2.0 * power, axis=0) / length**2  # (1 or A,)
    return jnp.fft.irfft(coeffs, n=length, axis=0) / jnp.sqrt(variance)


def make_colored(action_size: int, episode_length: int, name: str = "colored") -> NoiseProcess:
    """Colored noise with one ``episode_length``-step sequence per episode and action dimension."""
    action_size = positive_int(None, "action_size", action_size)
    episode_length = positive_int(None, "episode_length", episode_length)
    if episode_length < 2:
        raise ValueError(f"{name}: episode_length must be >= 2 for a spectrum, got {episode_length}")

    def init(key, params: ColoredParams) -> ColoredState:
        check_params(params, action_size)
        return ColoredState(sequence=draw_sequence(key, params.beta, episode_length, action_size))

    def reset(key, state: ColoredState, params: ColoredParams) -> ColoredState:
        return ColoredState(sequence=draw_sequence(key, params.beta, episode_length, action_size))

    def sample(key, state: ColoredState, obs, t, params: ColoredParams):
        t_value = concrete(t)
        if t_value is not None and np.any(t_value < 0):
            raise ValueError(f"{name}: step t must be >= 0, got {t_value}")
        row = jax.lax.dynamic_index_in_dim(state.sequence, jnp.asarray(t) % episode_length, keepdims=False)
        return params.sigma * row, state

    return NoiseProcess(name, action_size, keyword_checked(name, make_params), init, reset, sample)


def make_pink(action_size: int, episode_length: int) -> NoiseProcess:
    """Colored noise registered as "pink" (beta defaults to 1)."""
    return make_colored(action_size, episode_length, name="pink")
