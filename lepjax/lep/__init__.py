"""The learned exploration process (LEP) of Bogdanovic & Righetti 2019, Sec. II (SPEC.md section 5).

  data = lep.from_rollouts(rollouts, {"source": "ppo:reach", "env": "reach", "seeds": seeds})
  train, held = data.split(key, 0.1)                                     # by trajectory
  config = lep.LEPConfig(obs_size=..., act_size=..., h=20)               # one LSTM layer, 128 units
  params, history = lep.train_lep(key, config, train, held, lep.LEPTrainConfig(steps=5000))
  [(p10, h10), (p25, h25)] = lep.train_leps(keys, [config_h10, config_h25], train, held)  # one program
  lep.save_lep(path, params, config, {**data.provenance, "training": lep.summarize(history)})
  model = lep.load_lep(path, env=env)                                    # ValueError on a size mismatch
  noise = lep.make_lep_noise(model.config)                               # a lepjax.exploration.NoiseProcess
  cfg = ddpg.make_config(..., exploration=noise)
  hp = ddpg.make_hparams(cfg, noise={"model": model.params})             # scale defaults to 1

Observation contract: the LEP normalises its input with its own stored mean/std (from its training
data), so it must be fed RAW observations. ``make_lep_noise`` returns a process with
``obs_input == "raw"``, and DDPG passes such processes its raw observation (other processes get the
agent's normalised, clipped one).
"""
from lepjax.lep.dataset import TrajectoryDataset, concat, from_rollouts, load, random_windows, sample_windows
from lepjax.lep.io import LEPModel, check_compatible, load_lep, save_lep
from lepjax.lep.model import (
    DEFAULT_HIDDEN, LOG_STD_MAX, LOG_STD_MIN, LEPConfig, batch_nll, distribution, gaussian_nll, init_model, log_prob,
    nll, sample_step, step, step_nll, zero_carry,
)
from lepjax.lep.process import LEPNoiseParams, LEPNoiseProcess, LEPNoiseState, make_lep_noise
from lepjax.lep.train import LEPTrainConfig, summarize, train_lep, train_leps

__all__ = [
    "TrajectoryDataset", "concat", "from_rollouts", "load", "random_windows", "sample_windows",
    "LEPModel", "check_compatible", "load_lep", "save_lep",
    "DEFAULT_HIDDEN", "LOG_STD_MAX", "LOG_STD_MIN", "LEPConfig", "batch_nll", "distribution", "gaussian_nll",
    "init_model", "log_prob", "nll", "sample_step", "step", "step_nll", "zero_carry",
    "LEPNoiseParams", "LEPNoiseProcess", "LEPNoiseState", "make_lep_noise",
    "LEPTrainConfig", "summarize", "train_lep", "train_leps",
]
