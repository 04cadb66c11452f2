"""The campaign's cost model: estimated GPU seconds of a unit, and how many lanes one may hold.

  costs.estimate_s(cfg, "train", "noise", 400, cfg.total_steps)   # one H100, compilation included
  costs.max_lanes(cfg, "noise", cfg.total_steps)                  # memory and UNIT_MINUTES bound

``GPU_COST`` holds the measured rates it is built from, each with the run it was fitted to
(BENCHMARKS.md "The campaign"); ``lepjax bench runs`` sets the estimates beside the measured walls.
"""
from lepjax import replay
from lepjax.experiments import configs as K
from lepjax.experiments import lanes as LN

GPU_COST = {
    # one control step of B envs costs env_floor_s + B * env_s_per_ctrl (least squares, relative
    # error, over B = 100 / 400 / 1 600 / 6 400 / 25 600: H200 alone, force:contact, shipped physics:
    # 2.03 / 2.09 / 2.38 / 3.64 / 7.72 ms; experiments/results/gpu/env_alone_h200_2026-12-21)
    "env_floor_s": 2.02e-3,
    "env_s_per_ctrl": 2.29e-7,
    # one DDPG gradient step of L lanes costs grad_s + L * grad_s_per_lane (least squares over the train
    # seconds of paper lep1_ddpg, noise.0 (H100) and lep2_ddpg, noise.1 (H200), 200-400 lanes, after
    # their env steps by the line above: 418 / 438 / 334 / 425 s trained, 414 / 433 / 335 / 433 modelled)
    "grad_s": 2.80e-4,
    "grad_s_per_lane": 2.81e-6,
    # the same for the ``lillicrap`` preset's 400-300 networks (64-64 above), whose gradient step is
    # no longer latency-bound: per lane and step ~40 M fp32 FLOP of batch-64 GEMMs and ~19 MB of
    # optimiser / target traffic, both growing with the lanes. Fitted (two points, two unknowns) to
    # paper3 lillicrap_noise on the H100 with cuBLAS GEMMs (GPU_COMPILER_OPTIONS): 240 lanes, 38.57 s
    # per train chunk (experiments/results/gpu/gemm_flags_h100_2026-12-22; 64.6 s with XLA's untuned
    # Triton GEMMs) and 80 lanes, 21.2 s (experiments/results/gpu/campaign_h100_2026-12-22_s24)
    "lillicrap_grad_s": 7.88e-4,
    "lillicrap_grad_s_per_lane": 1.495e-5,
    "ppo_grad_s": 5.5e-4,  # one PPO minibatch step (H200 paper ppo, 180 lanes: 284 s trained, its env steps 196 s)
    "lstm_factor": 1.15,  # DDPG + LEP against DDPG per env step (CPU: 12-13 %, bench_train)
    "lep_data_s": 55.0,  # selecting and rolling out a source unit's policies (H200 paper lep1: 54 s)
    "lep_compile_s": 25.0,  # the LEP program (H200 paper lep1, one LEP per program: 38 / 30 / 46 / 84 s for h = 10 / 25 / 50 / 100)
    "lep_step_s_per_h": 2.9e-5,  # LEP training: seconds per gradient step and window step of the longest h
    # (the same fit; the LEPs of all h train as lanes of one program, latency-bound: the longest h's time)
    "compile_s": 60.0,  # a DDPG unit's programs, cold, --xla_gpu_autotune_level=0 (paper units: 57 / 55 s H100, 45 s H200)
    # parameter noise's programs (the perturbed actor copies, the stddev's adaptation) against Gaussian
    # noise's: train chunk 79.3 against 69.5 s compiled in one process on the H100
    # (experiments/results/gpu/profile_param_noise_h100_2026-12-23); paper3 param_noise.0 / .1 waited
    # 73 / 74 s (H100), param_noise.2 109 s (H200, fresh machine, alone; campaign_h200_2026-12-24_s29):
    # the factor covers the slowest within the model's 15 % (1.14 covered the H100's)
    "param_noise_compile_factor": 1.58,
    "ppo_compile_s": 82.0,  # a PPO unit's programs, cold (H200: paper ppo 36 s with default flags, paper3 more_ppo 82 s with autotuning off)
}


def bytes_per_lane(config: K.CampaignConfig, steps: int) -> float:
    """The train state of one DDPG lane, dominated by its replay ring (``lepjax.replay``)."""
    cap = config.replay_capacity(steps)
    per = replay.bytes_per_transition(17, 7, config.replay_dtype)
    final = cap // 300 * 17 * (2 if config.replay_dtype == "float16" else 4)
    return cap * per + final + 4 * 2**20  # + networks, optimisers, env states (ours: a few MiB)


def lep_estimate_s(config: K.CampaignConfig, together: bool = True) -> float:
    """Estimated seconds of an LEP unit on one H100: its LEPs (one per h) trained as lanes of one
    program (``together``, as ``lep_units.run_lep`` does on a GPU), or one program after another (records
    with ``lep_fit`` "one_by_one", and those from before it was recorded)."""
    g, hs = GPU_COST, config.lep_hs()
    fits = [max(hs)] if together else hs
    return g["lep_data_s"] + sum(g["lep_compile_s"] + config.lep_steps * h * g["lep_step_s_per_h"] for h in fits)


COST_PARTS = ("compile", "env_floor", "env_per_env", "lstm", "grad_floor", "grad_per_lane", "eval", "ppo_update",
              "lep")
"""The parts of an estimate (``breakdown_s``), seconds on one H100: compilation; the env steps' floor
(``env_floor_s`` per sequential control step) and their part that grows with the batch (``env_s_per_ctrl``
per env); the LSTM of DDPG + LEP; the DDPG gradient steps' floor and their part that grows with the
lanes; the evaluation episodes; PPO's minibatch updates; an LEP unit's data and fits."""


def breakdown_s(config: K.CampaignConfig, kind: str, program: str, n_lanes: int, steps: int,
                compile_included: bool = True, agent: str = "baselines") -> dict:
    """``estimate_s`` by ``COST_PARTS`` (each key present, seconds; their sum is the estimate): which
    lever a unit's time waits on."""
    g = GPU_COST
    out = dict.fromkeys(COST_PARTS, 0.0)
    if kind == "lep":
        out["lep"] = lep_estimate_s(config)
        return out
    E = config.ppo_num_envs if program == "ppo" else config.ddpg_num_envs
    n_env = steps / E
    out["compile"] = compile_s(program) * compile_included
    out["env_floor"] = n_env * g["env_floor_s"]
    out["env_per_env"] = n_env * n_lanes * E * g["env_s_per_ctrl"]
    n_evals = steps / config.eval_every
    out["eval"] = n_evals * 500 * (g["env_floor_s"] + n_lanes * config.eval_episodes * g["env_s_per_ctrl"])
    if program == "ppo":
        updates = steps / (config.ppo_n_steps * E)
        out["ppo_update"] = updates * config.ppo_epochs * config.ppo_minibatches * g["ppo_grad_s"]
        return out
    if program == "lep":
        out["lstm"] = (out["env_floor"] + out["env_per_env"]) * (g["lstm_factor"] - 1.0)
    key = "lillicrap_grad_s" if agent == "lillicrap" else "grad_s"
    n_grad = steps / (100 * E) * config.ddpg_train_steps
    out["grad_floor"] = n_grad * g[key]
    out["grad_per_lane"] = n_grad * n_lanes * g[key + "_per_lane"]
    return out


def estimate_s(config: K.CampaignConfig, kind: str, program: str, n_lanes: int, steps: int,
               compile_included: bool = True, agent: str = "baselines") -> float:
    """Estimated seconds of a unit on one H100, compilation included unless not ``compile_included``
    (a unit whose programs were compiled ahead, while another one trained), its lanes trained with
    the ``agent`` preset (``GPU_COST``): the sum of ``breakdown_s``."""
    return sum(breakdown_s(config, kind, program, n_lanes, steps, compile_included, agent).values())


def unit_breakdown_s(config: K.CampaignConfig, unit) -> dict:
    """``breakdown_s`` of a planned unit (``units.Unit``): its lanes' steps and agent preset."""
    if unit.kind == "lep":
        return breakdown_s(config, "lep", unit.program, 0, 0)
    steps = {LN.steps_of(config, ln) for ln in unit.lanes}
    if len(steps) != 1:
        raise ValueError(f"costs: unit {unit.name} mixes lanes of {sorted(steps)} steps; a plan's units hold one pool each")
    return breakdown_s(config, "train", unit.program, len(unit.lanes), steps.pop(), agent=unit.agent_preset or "baselines")


def compile_s(program: str) -> float:
    """The compilation share of a train unit's estimate (``estimate_s``): what a unit whose programs
    were compiled ahead, while another one trained, does not wait for."""
    if program == "ppo":
        return GPU_COST["ppo_compile_s"]
    return GPU_COST["compile_s"] * (GPU_COST["param_noise_compile_factor"] if program == "param_noise" else 1.0)


def memory_lanes(config: K.CampaignConfig, program: str, steps: int) -> int:
    """Most lanes one train unit may hold by memory (DDPG: ``unit_memory_gib``) and ``unit_lanes``."""
    cap = config.unit_lanes or 1 << 30
    if program != "ppo":
        cap = min(cap, int(config.unit_memory_gib * 2**30 // bytes_per_lane(config, steps)))
    return max(cap, 1)


def max_lanes(config: K.CampaignConfig, program: str, steps: int, agent: str = "baselines") -> int:
    """Most lanes of the ``agent`` preset one train unit may hold: ``memory_lanes`` and the time budget
    (``UNIT_MINUTES``)."""
    lo, hi = 1, memory_lanes(config, program, steps)
    while lo < hi:  # the most lanes within UNIT_MINUTES (estimate_s grows with the lanes)
        mid = (lo + hi + 1) // 2
        if estimate_s(config, "train", program, mid, steps, agent=agent) <= K.UNIT_MINUTES * 60:
            lo = mid
        else:
            hi = mid - 1
    return max(lo, 1)


__all__ = ["GPU_COST", "COST_PARTS", "bytes_per_lane", "lep_estimate_s", "breakdown_s", "estimate_s", "unit_breakdown_s",
           "compile_s", "memory_lanes", "max_lanes"]
