"""Every experiment preset: figures 3-7 and the continuous-learning pipeline (``CampaignConfig``), and
Fig. 1, the point-mass toy (``Fig1Config``).

``CampaignConfig`` is one whole experiment: the figures (tasks 1-4, their instances and seeds, the
method grids), the agents' settings shared by every lane, and the continuous-learning pipeline that
makes the LEPs (PPO on task-1 instances -> LEP1 -> DDPG + LEP1 on task-2 and task-3 instances ->
LEP2). ``lepjax.experiments.campaign.plan`` cuts it into units.

  cfg = configs.preset("paper")                    # the paper's protocol (a GPU)
  cfg = configs.preset("quick", seeds=2)           # any field as an override
  cfg = configs.with_overrides(cfg, ["seeds=3", "gaussian=0.1,0.2"])   # the CLI's --set

Presets (``PRESETS``):
  tiny    CPU test: one instance per figure, a few hundred steps, a 16-unit LEP (nothing learns).
  quick   CPU, minutes: 2 instances per figure, short runs, the data flow end to end.
  paper   the paper's protocol: one run per task instance (6 / 6 / 18 / 50 instances), DDPG with
          Gaussian and OU noise over the sigma grid, DDPG + LEP over the h grid, PPO; 100 pipeline
          policies per task.
  paper3  our stronger protocol: paper + 3 seeds per instance, pink noise, parameter noise and gSDE
          (beyond the paper), and a sensitivity row with the ``lillicrap`` DDPG preset.

Numbers the paper gives: the instance counts, the 100 pipeline policies, the method families. Every
other value is ours and is defined (with its reason) in this module. ``paper`` and ``paper3`` step 16
envs per lane with 200 gradient steps per cycle of 1 600 transitions (a gradient step per 8
transitions; Baselines: 50 per 100, i.e. one per 2) and store the replay in float16: the GPU budget
of issue 14 (BENCHMARKS.md, "The campaign").
"""
import dataclasses
import numbers

from lepjax import validation as V
from lepjax.lep.model import DEFAULT_HIDDEN

WHO = "config"

FIGS = ("fig3", "fig4", "fig5", "fig6")
"""Figures with runs of their own; fig7 pools fig6's runs over every parametrization."""
FIG_TASK = {"fig3": "reach", "fig4": "force", "fig5": "circle", "fig6": "circle_force", "fig7": "circle_force"}
FIG_LEP = {"fig3": "lep1", "fig4": "lep1", "fig5": "lep1", "fig6": "lep2", "fig7": "lep2"}
FIG_SALT = {"fig3": 3, "fig4": 4, "fig5": 5, "fig6": 6}  # figure lanes: instance keys and lane keys
PIPE_SALT = {"reach": 11, "force": 12, "circle": 13}  # pipeline lanes: the same, another salt per task
SIGMA_GRID = (0.05, 0.1, 0.2, 0.3, 0.5)  # SPEC section 6: Gaussian, OU (and pink, gSDE, param noise)
H_GRID = (10, 25, 50, 100)  # SPEC section 6: LEP window lengths (suggested)
PAPER_FIG_INSTANCES = (6, 6, 18, 50)  # paper Figs. 3-6
PAPER_PIPE_INSTANCES = 100  # paper Sec. V-A, V-C: "100 policies" per task
PAPER_STEPS = 1_024_000
"""Env steps per lane, every method and the pipeline (ours: the paper gives none; Baselines' 1e6,
rounded to 20 curve points of 51 200)."""
PAPER_EVAL_EVERY = 51_200  # env steps between curve points (ours; shared by DDPG and PPO)
PAPER_EVAL_EPISODES = 10  # noise-free episodes per curve point (ours)
PAPER_NUM_ENVS = 16
"""Envs per lane on the GPU (ours): 1 M transitions take 64 k sequential steps instead of 1 M."""
PAPER_DDPG_TRAIN_STEPS = 200  # gradient steps per DDPG cycle of 100 x 16 transitions (ours: 1 per 8)
PAPER_PPO_N_STEPS = 128  # PPO steps per env per update: 128 x 16 = Baselines' 2048 per update
PAPER_ROLLOUT_EPISODES = 10  # noise-free episodes per counted policy for the LEP data (ours)
PAPER_MIN_POLICIES = 10  # fewest solved policies per task to train an LEP on (ours)
PAPER_LEP_H = 25  # the pipeline's own LEP window (ours: the middle of the h grid)
PAPER_LEP_HIDDEN = 128  # LSTM units (ours, lepjax.lep.model.DEFAULT_HIDDEN)
PAPER_LEP_STEPS = 20_000  # LEP gradient steps (ours)
LILLICRAP_OU_SIGMA = 0.2  # Lillicrap et al. 2016 Sec. 7: OU theta 0.15, sigma 0.2 (the sensitivity row)
LILLICRAP_SETTABLE = {"actor_lr": float, "critic_lr": float, "critic_l2": float, "gamma": float, "tau": float,
                      "hidden": lambda v: tuple(int(x) for x in v.split("x")), "init": str}
"""What ``lillicrap_set`` may change in the ``lillicrap`` DDPG preset (``lepjax.agents.ddpg``): its
hyperparameters, and its networks' hidden sizes (written "64x64") and init ("glorot", "fan_in")."""
LEP_STAGES = ("lep1", "lep2")  # the pipeline's LEP units (paper Sec. II-C: LEP1 from PPO, LEP2 from DDPG + LEP1)
UNIT_MEMORY_GIB = 60.0
"""Train state per unit program (ours): an 80 GB H100 leaves about 79 GiB to XLA, and the rest is
for temporaries and the evaluation."""
UNIT_MINUTES = 8.0
"""Estimated GPU minutes a unit may take, compilation included (ours: a command may run 10 min)."""


@dataclasses.dataclass(frozen=True)
class CampaignConfig:
    """One experiment. Tuples of grids may be empty (the family is not run). ``instances`` gives the
    evaluation instances per figure, in ``FIGS`` order; ``figures`` which figures run at all."""

    preset: str = "custom"
    figures: tuple = FIGS
    instances: tuple = PAPER_FIG_INSTANCES
    seeds: int = 1
    total_steps: int = PAPER_STEPS
    eval_every: int = PAPER_EVAL_EVERY
    eval_episodes: int = PAPER_EVAL_EPISODES
    # method grids (figure lanes)
    gaussian: tuple = SIGMA_GRID
    ou: tuple = SIGMA_GRID
    pink: tuple = ()
    gsde: tuple = ()
    param_noise: tuple = ()
    lep_h: tuple = H_GRID
    ppo: bool = True
    lillicrap: bool = False
    lillicrap_set: tuple = dataclasses.field(default=(), metadata={"items": str})
    """Changes to the ``lillicrap`` preset of that row's lanes, as "FIELD=VALUE" (``LILLICRAP_SETTABLE``,
    e.g. "tau=0.01", "hidden=64x64"): a sensitivity folder asks which part of the preset matters."""
    # agents (every lane)
    ddpg_num_envs: int = PAPER_NUM_ENVS
    ddpg_train_steps: int = PAPER_DDPG_TRAIN_STEPS
    ddpg_batch_size: int = 64
    ddpg_replay: int = 1_000_000
    replay_dtype: str = "float16"
    ppo_num_envs: int = PAPER_NUM_ENVS
    ppo_n_steps: int = PAPER_PPO_N_STEPS
    ppo_minibatches: int = 32
    ppo_epochs: int = 10
    lep_scale: float = 1.0  # the paper adds raw LEP samples
    # continuous-learning pipeline
    pipe_instances: int = PAPER_PIPE_INSTANCES
    pipe_steps: int = PAPER_STEPS
    rollout_episodes: int = PAPER_ROLLOUT_EPISODES
    solved_only: bool = True
    min_policies: int = PAPER_MIN_POLICIES
    fallback_unsolved: tuple = dataclasses.field(default=(), metadata={"items": str})
    """The LEP stages ("lep1", "lep2") that, where fewer than ``min_policies`` pipeline policies solved
    their task, train on the ``min_policies`` best by final return instead (the unit records it);
    other stages fail then. A bool in older records: true is both stages."""
    pipe_lep_h: int = PAPER_LEP_H
    lep_hidden: int = PAPER_LEP_HIDDEN
    lep_steps: int = PAPER_LEP_STEPS
    lep_eval_every: int = 500
    lep_batch: int = 64
    lep_lr: float = 1e-3
    lep_val_frac: float = 0.1
    lep_val_windows: int = 1024
    # seeds (lane keys fold in the figure / task salt, the instance and the seed index: a lane's key
    # does not depend on how many instances, seeds or methods there are)
    seed: int = 0
    instance_seed: int = 1000
    pipe_instance_seed: int = 0
    # units
    unit_memory_gib: float = UNIT_MEMORY_GIB
    unit_lanes: int = 0  # most lanes per train unit (0: the memory and time budgets decide)
    unit_parts: tuple = dataclasses.field(default=(), metadata={"items": str})
    """How many equal units each pool of lanes is cut into, as "pool=k" (pool: "noise:1024000:baselines",
    the unit name, steps and agent preset); a pool not named is cut by the memory and time budgets.
    A campaign records it the first time it runs (``campaign.frozen``), so a refit of the cost model
    (``costs.GPU_COST``) never re-splits the units of a results folder."""
    chunk_evals: int = 1  # curve points per jitted chunk (progress granularity)
    cpu_fast_compile: bool = False  # XLA:CPU optimisation level 0 (test-size runs compile 2x faster)

    def __post_init__(self):
        for f in dataclasses.fields(self):
            if f.type in (int, "int"):
                low = 0 if f.name in ("seed", "instance_seed", "pipe_instance_seed", "unit_lanes") else 1
                object.__setattr__(self, f.name, V.integer(WHO, f.name, getattr(self, f.name), low=low))
            elif f.type in (float, "float"):
                V.positive_fields(WHO, self, floats=(f.name,))
            elif f.type in (bool, "bool") and not isinstance(getattr(self, f.name), bool):
                raise ValueError(f"{WHO}: {f.name} must be true or false, got {getattr(self, f.name)!r}")
        figs = tuple(self.figures)
        for fig in figs:
            V.one_of(WHO, "figure", fig, FIGS)
        if not figs or len(set(figs)) != len(figs):
            raise ValueError(f"{WHO}: figures must be distinct names out of {list(FIGS)}, got {list(figs)}")
        object.__setattr__(self, "figures", tuple(f for f in FIGS if f in figs))
        inst = V.positive_ints(WHO, "instances", self.instances, min_len=len(FIGS))
        if len(inst) != len(FIGS):
            raise ValueError(f"{WHO}: instances must be {len(FIGS)} positive ints (per figure {list(FIGS)}), "
                             f"got {list(inst)}")
        object.__setattr__(self, "instances", inst)
        for name in ("gaussian", "ou", "pink", "gsde", "param_noise"):
            vals = tuple(V.positive_float(WHO, name, v) for v in getattr(self, name))
            if len(set(vals)) != len(vals):
                raise ValueError(f"{WHO}: {name} sigmas must be distinct, got {list(vals)}")
            object.__setattr__(self, name, vals)
        hs = V.positive_ints(WHO, "lep_h", self.lep_h, min_len=0)
        if len(set(hs)) != len(hs):
            raise ValueError(f"{WHO}: lep_h must be distinct positive ints, got {list(hs)}")
        object.__setattr__(self, "lep_h", hs)
        V.one_of(WHO, "replay_dtype", self.replay_dtype, ("float32", "float16"))
        for part in self.unit_parts:
            pool, sep, k = str(part).rpartition("=")
            if not sep or not pool or not k.isdigit() or int(k) < 1:
                raise ValueError(f"{WHO}: unit_parts item {part!r}: expected POOL=K with K >= 1, "
                                 "e.g. noise:1024000:baselines=2")
        object.__setattr__(self, "unit_parts", tuple(str(p) for p in self.unit_parts))
        self.lillicrap_changes()  # ValueError naming a bad item
        object.__setattr__(self, "lillicrap_set", tuple(str(x) for x in self.lillicrap_set))
        fb = self.fallback_unsolved
        fb = LEP_STAGES if fb is True else () if fb is False else tuple(fb)
        for stage in fb:
            V.one_of(WHO, "fallback_unsolved stage", stage, LEP_STAGES)
        object.__setattr__(self, "fallback_unsolved", tuple(s for s in LEP_STAGES if s in fb))
        for name in ("total_steps", "pipe_steps"):
            if getattr(self, name) % self.eval_every:
                raise ValueError(f"config: {name} {getattr(self, name)} must be a multiple of eval_every {self.eval_every}")
        if self.eval_every % (100 * self.ddpg_num_envs):
            raise ValueError(f"config: eval_every {self.eval_every} must be a multiple of a DDPG cycle, "
                             f"100 x ddpg_num_envs = {100 * self.ddpg_num_envs}")
        if self.eval_every % (self.ppo_n_steps * self.ppo_num_envs):
            raise ValueError(f"config: eval_every {self.eval_every} must be a multiple of a PPO update, "
                             f"ppo_n_steps x ppo_num_envs = {self.ppo_n_steps * self.ppo_num_envs}")
        for name in ("total_steps", "pipe_steps"):
            if (getattr(self, name) // self.eval_every) % self.chunk_evals:
                raise ValueError(f"config: chunk_evals {self.chunk_evals} must divide the "
                                 f"{getattr(self, name) // self.eval_every} curve points of {name}")
        if not 0.0 < self.lep_val_frac < 1.0:
            raise ValueError(f"config: lep_val_frac must lie in (0, 1), got {self.lep_val_frac}")
        if self.min_policies > self.pipe_instances:
            raise ValueError(f"config: min_policies {self.min_policies} exceeds pipe_instances {self.pipe_instances}")
        if self.min_policies * self.rollout_episodes < 2:
            raise ValueError("config: min_policies * rollout_episodes must be >= 2 (the LEP's held-out split)")

    # ---- derived
    def lillicrap_changes(self) -> tuple:
        """``lillicrap_set`` as ({DDPGConfig field: value}, {DDPGHParams field: value}), validated
        against ``ddpg.make_config("lillicrap")``; ValueError naming the item otherwise."""
        from lepjax.agents import ddpg  # noqa: PLC0415  (configs stays importable without the agents)

        config_kw, hparams_kw = {}, {}
        for item in self.lillicrap_set:
            key, sep, text = str(item).partition("=")
            if not sep or key not in LILLICRAP_SETTABLE:
                raise ValueError(f"{WHO}: lillicrap_set item {item!r}: expected FIELD=VALUE with FIELD one of "
                                 f"{sorted(LILLICRAP_SETTABLE)}, e.g. tau=0.01 or hidden=64x64")
            try:
                value = LILLICRAP_SETTABLE[key](text)
            except ValueError:
                raise ValueError(f"{WHO}: lillicrap_set item {item!r}: {text!r} is not a valid {key}") from None
            (config_kw if key in ("hidden", "init") else hparams_kw)[key] = value
        try:
            ddpg.make_hparams(ddpg.make_config("lillicrap", **config_kw), **hparams_kw)
        except ValueError as e:
            raise ValueError(f"{WHO}: lillicrap_set {list(self.lillicrap_set)}: {e}") from None
        return config_kw, hparams_kw

    def fig_instances(self, fig: str) -> int:
        return self.instances[FIGS.index("fig6" if fig == "fig7" else fig)]

    def replay_capacity(self, steps: int) -> int:
        """The ring per lane: ``ddpg_replay`` but no more than the lane's steps (a bigger ring is
        never filled), a multiple of ``ddpg_num_envs``, at least one batch."""
        E = self.ddpg_num_envs
        cap = max(min(self.ddpg_replay, steps), self.ddpg_batch_size, E)
        return -(-cap // E) * E

    def lep_hs(self) -> tuple:
        """Every h an LEP is trained for: the figures' grid and the pipeline's own."""
        return tuple(sorted(set(self.lep_h) | {self.pipe_lep_h}))

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


_TINY = dict(
    instances=(1, 1, 1, 1), seeds=1, total_steps=400, eval_every=200, eval_episodes=1, gaussian=(0.2,), ou=(),
    lep_h=(10,), ppo=True, ddpg_num_envs=1, ddpg_train_steps=10, ddpg_batch_size=32, replay_dtype="float32",
    ppo_num_envs=1, ppo_n_steps=200, ppo_minibatches=4, ppo_epochs=1, pipe_instances=2, pipe_steps=400,
    rollout_episodes=2, min_policies=2, fallback_unsolved=LEP_STAGES, pipe_lep_h=10, lep_hidden=16, lep_steps=40,
    lep_eval_every=20, lep_batch=16, lep_val_frac=0.25, lep_val_windows=64, cpu_fast_compile=True)
PRESETS = {
    "tiny": _TINY,
    # CPU, about 10 minutes for one figure: 2 instances, DDPG (Gaussian 0.2) with Baselines' 1 env and
    # 50 gradient steps per 100 (its curve rises above doing nothing within 100 k steps), DDPG + LEP of
    # a pipeline as short (2 PPO policies: the LEP shows the data flow, not the claim), PPO.
    "quick": dict(
        instances=(2, 2, 2, 2), seeds=1, total_steps=102_400, eval_every=12_800, eval_episodes=2, gaussian=(0.2,),
        ou=(), lep_h=(25,), ddpg_num_envs=1, ddpg_train_steps=50, replay_dtype="float32", ppo_num_envs=1,
        ppo_n_steps=256, ppo_minibatches=4, ppo_epochs=4, pipe_instances=2, pipe_steps=102_400, rollout_episodes=6,
        min_policies=2, fallback_unsolved=LEP_STAGES, lep_hidden=64, lep_steps=2000, lep_eval_every=250,
        lep_val_frac=0.25, lep_val_windows=512, chunk_evals=2),
    "paper": dict(),
    "paper3": dict(seeds=3, pink=SIGMA_GRID, gsde=SIGMA_GRID, param_noise=SIGMA_GRID, lillicrap=True),
}
PRESET_NAMES = tuple(PRESETS)


def preset(name: str, **overrides) -> CampaignConfig:
    """The ``name`` preset (``PRESETS``) with ``overrides`` (CampaignConfig fields)."""
    return V.dataclass_from_preset(CampaignConfig, WHO, PRESETS, name, overrides, what="field")


# --------------------------------------------------------------------------- Fig. 1 (the point-mass toy)
# Its config: a frozen dataclass validated on construction, its presets, and the constants it defaults
# to (none is fixed by the paper, whose toy has no numbers at all). ``lepjax.experiments.fig1_pointmass``
# runs it.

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
FIG1_WHO = "fig1"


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
        object.__setattr__(self, "seed", V.integer(FIG1_WHO, "seed", self.seed, low=0))
        V.positive_fields(
            FIG1_WHO, self, ints=("n_pairs", "rollouts_per_pair", "n_queries", "grid_points", "lep_h", "lep_hidden",
                             "lep_steps", "lep_batch", "lep_eval_every", "lep_val_windows"),
            floats=("action_noise_std", "query_box", "query_min_ahead", "visit_bw", "lep_lr"))
        if self.action_noise_std > 1.0:
            raise ValueError(f"{FIG1_WHO}: action_noise_std must be <= 1 rad (wrapped-normal kernel), got {self.action_noise_std}")
        V.one_of(FIG1_WHO, "action_repr", self.action_repr, ACTION_REPRS)
        ks = self.history_lengths
        if (not isinstance(ks, (list, tuple)) or not ks or any(isinstance(k, bool) or not isinstance(k, numbers.Integral) for k in ks)
                or list(ks) != sorted(set(ks)) or ks[0] != 0):
            raise ValueError(f"{FIG1_WHO}: history_lengths must be increasing distinct ints starting at 0, got {ks!r}")
        object.__setattr__(self, "history_lengths", tuple(int(k) for k in ks))
        if ks[-1] > self.lep_h - 1:
            raise ValueError(f"{FIG1_WHO}: max history length {ks[-1]} needs lep_h >= {ks[-1] + 1} (the LEP reads k + 1 "
                             f"states of a window), got lep_h = {self.lep_h}")
        if self.lep_steps % self.lep_eval_every:
            raise ValueError(f"{FIG1_WHO}: lep_steps {self.lep_steps} must be a multiple of lep_eval_every")
        if self.grid_points < MIN_GRID_POINTS:
            raise ValueError(f"{FIG1_WHO}: grid_points must be >= {MIN_GRID_POINTS}, got {self.grid_points}")

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


FIG1_PRESETS = {
    # The test's: ~10 s on 2 slow CPU cores with a warm compilation cache.
    "tiny": dict(n_pairs=256, n_queries=32, history_lengths=(0, 1, 2, 3, 5), lep_h=6, lep_hidden=16, lep_steps=800,
                 lep_batch=32, lep_eval_every=400, lep_val_windows=256),
    # CPU: ~30 s on 2 slow cores (cold compilation cache).
    "quick": dict(n_pairs=1000, n_queries=128, lep_hidden=64, lep_steps=5000),
    # One GPU (or a patient CPU): 1000 pairs x 4 rollouts, the default 128-unit LEP, 5000 steps.
    "paper": dict(n_pairs=1000, rollouts_per_pair=4, n_queries=256, history_lengths=(0, 1, 2, 3, 5, 8, 12, 15),
                  lep_h=16, lep_hidden=DEFAULT_HIDDEN, lep_steps=5000, lep_batch=128, lep_lr=3e-3,
                  lep_eval_every=500, lep_val_windows=2048),
}


def fig1_config(preset: str = "quick", overrides: dict = None) -> Fig1Config:
    """Fig. 1's ``preset`` (``FIG1_PRESETS``) with ``overrides`` ({field: value}; unknown keys raise)."""
    return V.dataclass_from_preset(Fig1Config, FIG1_WHO, FIG1_PRESETS, preset, dict(overrides or {}),
                                   what="config key")



def parse_value(cls, key: str, text: str):
    """``text`` as the type of dataclass ``cls``'s field ``key``: int, float, bool (true/false/1/0),
    str, or a comma-separated tuple (empty text: ()). ValueError naming the field otherwise."""
    fields = {f.name: f for f in dataclasses.fields(cls) if f.name != "preset"}
    if key not in fields:
        raise ValueError(f"--set: unknown field {key!r}; valid: {sorted(fields)}")
    f = fields[key]
    default = f.default if f.default is not dataclasses.MISSING else None
    try:
        if f.type in (bool, "bool"):
            if text.lower() not in ("true", "false", "1", "0"):
                raise ValueError("expected true or false")
            return text.lower() in ("true", "1")
        if f.type in (tuple, "tuple"):
            items = [v.strip() for v in text.split(",") if v.strip()]
            kind = f.metadata.get("items") or (str if default and isinstance(default[0], str) else int if (
                default and all(isinstance(v, int) for v in default)) else float)
            return tuple(kind(v) for v in items)
        if f.type in (int, "int"):
            return int(text)
        if f.type in (float, "float"):
            return float(text)
        return text
    except ValueError as e:
        raise ValueError(f"--set {key}={text}: not a valid {f.type if isinstance(f.type, str) else f.type.__name__} "
                         f"({e})") from None


def parse_overrides(cls, pairs) -> dict:
    """``["FIELD=VALUE", ...]`` (the CLI's ``--set``) as overrides of dataclass ``cls``'s fields."""
    out = {}
    for pair in pairs or ():
        key, sep, text = str(pair).partition("=")
        if not sep or not key.strip():
            raise ValueError(f"--set {pair!r}: expected FIELD=VALUE")
        out[key.strip()] = parse_value(cls, key.strip(), text.strip())
    return out


def with_overrides(config, pairs):
    """``config`` (a frozen dataclass) with the ``--set`` pairs applied."""
    return dataclasses.replace(config, **parse_overrides(type(config), pairs))


__all__ = ["Fig1Config", "FIG1_PRESETS", "fig1_config", "ACTION_NOISE_STD", "ACTION_REPRS", "CampaignConfig", "PRESETS", "PRESET_NAMES", "preset", "parse_value", "parse_overrides", "with_overrides",
           "FIGS", "FIG_TASK", "FIG_LEP", "SIGMA_GRID", "H_GRID"]
