"""Fig. 1's config: a frozen dataclass validated on construction, its presets, and the constants it
defaults to (none is fixed by the paper, whose toy has no numbers at all).

    cfg = make_config("quick", {"seed": 1})        # a preset with overrides (unknown keys raise)
    cfg.to_dict()                                  # what config.json and fig1_data.npz store
"""
import dataclasses
import numbers

from lepjax import lep, validation

ACTION_NOISE_STD = 0.3  # ours: heading noise std [rad] (17 deg) of every policy, pi_i = WN(phi_i(s), sigma^2).
# Small enough that a noisy policy keeps e^{-sigma^2/2} = 96 % of its progress per step and still reaches
# its goal; large enough that the mixtures' entropies stay far from a point mass's and that one observed step
# pins the heading only to about +-sigma sqrt(2), so the focusing still improves over the next steps.
QUERY_BOX = 0.25  # ours: query states lie in |x|, |y| <= 0.25 of the [-1, 1]^2 arena. The arena is bounded, so
# goals surround a state evenly only near its centre: the state-only mixture's circular variance is 0.98 at
# (0, 0), 0.83 at (0.25, 0), 0.76 at (0.25, 0.25) but 0.67 at (0.5, 0) and 0.55 at (0.5, 0.5).
QUERY_MIN_AHEAD = 0.2  # ours: m (4 steps) a query state must still be from its goal (policy still straight).
VISIT_BW = 0.05  # ours: m, path-kernel width of the "visiting" mixture (one step; the lateral noise
# spread of a path, speed * sigma * sqrt(steps), is 0.03-0.08 m).
GRID_POINTS = 720  # ours: 0.5-deg periodic grid for densities (sigma = 17 deg is resolved by ~34 points).
MIN_GRID_POINTS = 64  # ours: the coarsest density grid accepted (5.6 deg, still 3 points per sigma)
ACTION_REPRS = ("direction", "heading")  # the LEP's action representation (package docstring)
LEP_LR = 1e-2  # ours: Adam step (LEPTrainConfig's default is 1e-3). The heading is carried only by position
# differences of 0.05 m (0.1 normalised units) that the LSTM must amplify ~10x; with 512 pairs, 32 units and
# 1000 steps at 3e-3 it only used histories of >= 3 states (variance 0.88, 0.53 at k = 1, 2), at 1e-2 / 2000 steps
# from k = 2 on (0.35, 0.05); the quick preset (64 units, 5000 steps) uses k = 1 too.
WHO = "fig1"


@dataclasses.dataclass(frozen=True)
class Fig1Config:
    """One Fig. 1 computation. Sizes are counts; lengths in m; angles in rad."""

    preset: str = "custom"
    seed: int = 0
    n_pairs: int = 512  # policies (start/goal pairs): the analytic mixture and the LEP's data
    rollouts_per_pair: int = 1  # noisy trajectories per pair in the LEP data
    n_queries: int = 64
    history_lengths: tuple = (0, 1, 2, 3, 5, 8)  # k: transitions of history before the query state
    action_noise_std: float = ACTION_NOISE_STD
    query_box: float = QUERY_BOX
    query_min_ahead: float = QUERY_MIN_AHEAD
    visit_bw: float = VISIT_BW
    grid_points: int = GRID_POINTS
    action_repr: str = "direction"  # the LEP's (package docstring)
    lep_h: int = 10
    lep_hidden: int = 32
    lep_lr: float = LEP_LR
    lep_steps: int = 3000
    lep_batch: int = 64
    lep_eval_every: int = 500
    lep_val_windows: int = 512

    def __post_init__(self):
        object.__setattr__(self, "seed", validation.integer(WHO, "seed", self.seed, low=0))
        validation.positive_fields(
            WHO, self, ints=("n_pairs", "rollouts_per_pair", "n_queries", "grid_points", "lep_h", "lep_hidden",
                             "lep_steps", "lep_batch", "lep_eval_every", "lep_val_windows"),
            floats=("action_noise_std", "query_box", "query_min_ahead", "visit_bw", "lep_lr"))
        if self.action_noise_std > 1.0:
            raise ValueError(f"{WHO}: action_noise_std must be <= 1 rad (wrapped-normal kernel), got {self.action_noise_std}")
        validation.one_of(WHO, "action_repr", self.action_repr, ACTION_REPRS)
        ks = self.history_lengths
        if (not isinstance(ks, (list, tuple)) or not ks or any(isinstance(k, bool) or not isinstance(k, numbers.Integral) for k in ks)
                or list(ks) != sorted(set(ks)) or ks[0] != 0):
            raise ValueError(f"{WHO}: history_lengths must be increasing distinct ints starting at 0, got {ks!r}")
        object.__setattr__(self, "history_lengths", tuple(int(k) for k in ks))
        if ks[-1] > self.lep_h - 1:
            raise ValueError(f"{WHO}: max history length {ks[-1]} needs lep_h >= {ks[-1] + 1} (the LEP reads k + 1 "
                             f"states of a window), got lep_h = {self.lep_h}")
        if self.lep_steps % self.lep_eval_every:
            raise ValueError(f"{WHO}: lep_steps {self.lep_steps} must be a multiple of lep_eval_every")
        if self.grid_points < MIN_GRID_POINTS:
            raise ValueError(f"{WHO}: grid_points must be >= {MIN_GRID_POINTS}, got {self.grid_points}")

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


PRESETS = {
    # The test's: ~10 s on 2 slow CPU cores with a warm compilation cache.
    "tiny": dict(n_pairs=256, n_queries=32, history_lengths=(0, 1, 2, 3, 5), lep_h=6, lep_hidden=16, lep_steps=800,
                 lep_batch=32, lep_eval_every=400, lep_val_windows=256),
    # CPU: ~30 s on 2 slow cores (cold compilation cache).
    "quick": dict(n_pairs=1000, n_queries=128, lep_hidden=64, lep_steps=5000),
    # One GPU (or a patient CPU): 1000 pairs x 4 rollouts, the default 128-unit LEP, 5000 steps.
    "paper": dict(n_pairs=1000, rollouts_per_pair=4, n_queries=256, history_lengths=(0, 1, 2, 3, 5, 8, 12, 15),
                  lep_h=16, lep_hidden=lep.DEFAULT_HIDDEN, lep_steps=5000, lep_batch=128, lep_lr=3e-3,
                  lep_eval_every=500, lep_val_windows=2048),
}


def make_config(preset: str = "quick", overrides: dict = None) -> Fig1Config:
    """The preset's config with ``overrides`` ({field: value}; unknown keys raise), validated."""
    return validation.dataclass_from_preset(Fig1Config, WHO, PRESETS, preset, dict(overrides or {}),
                                            what="config key")


__all__ = ["Fig1Config", "PRESETS", "make_config", "ACTION_NOISE_STD", "ACTION_REPRS"]
