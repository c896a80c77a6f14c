"""The SB3 callbacks of training and the zero-initialized residual: the evaluation that
selects the kept model (:class:`EvalCallbackFromStart`), the normalization statistics saved
beside it (:class:`SaveNormalizationCallback`), and :func:`zero_residual_init` (rl-zoo3's
route to it: :class:`ZeroResidualInit`). Importable from :mod:`agents.training` as well.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
from sb3_contrib import RecurrentPPO
from stable_baselines3 import PPO, SAC, TD3
from stable_baselines3.common.callbacks import BaseCallback, EvalCallback

from rrr3_gym.errors import InvalidInputError

__all__ = [
    "zero_residual_init",
    "ZeroResidualInit",
    "EvalCallbackFromStart",
    "SaveNormalizationCallback",
]


def zero_residual_init(model) -> None:
    """Zero the last layer of the policy's deterministic action (weights and bias): it is
    exactly 0 at the start, so training starts at the base controller's performance (the
    gradient still flows: d out / d W = the last hidden layer).

    PPO: the Gaussian mean (``policy.action_net``). SAC: the mean before tanh
    (``actor.mu``), and the state-dependent log-std layer set to the constant
    ``log_std_init`` (``policy_kwargs``; SB3 uses it only for gSDE otherwise), so the
    exploration starts at a chosen std instead of ~1 action unit. TD3: the actor's last
    linear layer before tanh, and its target copy."""
    import torch

    with torch.no_grad():
        if isinstance(model, (PPO, RecurrentPPO)):
            layers = [model.policy.action_net]
        elif isinstance(model, SAC):
            layers = [model.actor.mu]
            if not model.actor.use_sde:
                model.actor.log_std.weight.zero_()
                model.actor.log_std.bias.fill_(model.actor.log_std_init)
        elif isinstance(model, TD3):
            layers = [[m for m in model.actor.mu if isinstance(m, torch.nn.Linear)][-1]]
        else:
            raise InvalidInputError(f"model must be PPO, RecurrentPPO, SAC or TD3, got "
                                    f"{type(model).__name__}")  # fmt: skip
        for layer in layers:
            layer.weight.zero_()
            layer.bias.zero_()
        if isinstance(model, TD3):
            model.actor_target.load_state_dict(model.actor.state_dict())


class ZeroResidualInit(BaseCallback):
    """:func:`zero_residual_init` when training starts from scratch (``num_timesteps ==
    0``): rl-zoo3's route to it (``callback: agents.training.ZeroResidualInit``). List it
    before any evaluation callback."""

    def _on_training_start(self) -> None:
        if self.model.num_timesteps == 0:
            zero_residual_init(self.model)

    def _on_step(self) -> bool:
        return True


class EvalCallbackFromStart(EvalCallback):
    """SB3's ``EvalCallback`` that also evaluates before the first update (the learning
    curve starts at the initial policy: the base controller for a zero-initialized
    residual), logs each evaluation's RMS position error and wall-clock time, and, when
    resuming, continues the existing ``evaluations.npz``.

    Every evaluation runs the same episodes: the eval env is seeded with ``seed`` (robot i:
    ``seed + i``) before each one, so on a task that draws its robot per episode the
    models are compared on the same robots (SB3 would continue the random streams: a new
    draw at each evaluation, and the "best" model the luckiest). ``keep_metric`` says which
    model is the best one saved to ``best_model_save_path`` (``callback_on_new_best`` then
    runs): ``"return"`` the highest mean return (SB3's rule), ``"rms_position_error"`` the
    lowest mean RMS position error among the evaluations whose episodes last longest
    (:meth:`_score`).

    ``evaluations.npz`` gets, beside SB3's ``timesteps``, ``results`` (returns) and
    ``ep_lengths``: ``rms_position_error_mm`` (per episode, over the agent steps' ``info
    ["tracking_error"]``, 100 Hz; the eval env must pass that info entry) and
    ``wall_seconds`` (since ``learn`` started, earlier runs of a resumed run and the
    evaluations included)."""

    def __init__(self, *args, resume: bool = False, seed: int | None = None,
                 keep_metric: str = "return", best_model_save_path=None,
                 callback_on_new_best: BaseCallback | None = None, **kwargs) -> None:  # fmt: skip
        if keep_metric not in ("return", "rms_position_error"):
            raise InvalidInputError(f"keep_metric must be 'return' or 'rms_position_error', "
                                    f"got {keep_metric!r}")  # fmt: skip
        if kwargs.get("log_path") is None:  # SB3 records the evaluations only with a log
            raise InvalidInputError("EvalCallbackFromStart needs log_path (evaluations.npz)")
        super().__init__(*args, **kwargs)  # the best model: this class's rule, not SB3's
        self._resume = resume
        self._seed = seed
        self.keep_metric = keep_metric
        self.best_score: tuple[float, ...] | None = None
        self._best_path = best_model_save_path
        self._on_new_best = callback_on_new_best
        if callback_on_new_best is not None:
            callback_on_new_best.parent = self
        self.evaluations_rms: list[list[float]] = []
        self.evaluations_wall: list[float] = []
        self._wall_offset = 0.0
        self._start = time.perf_counter()
        self._squares = self._samples = np.zeros(0)

    def _init_callback(self) -> None:
        super()._init_callback()
        # EvalCallback's log_path is ".../evaluations"; np.savez appends ".npz"
        saved = None if self.log_path is None else Path(f"{self.log_path}.npz")
        if self._resume and saved is not None and saved.is_file():
            old = np.load(saved)
            self.evaluations_timesteps = [int(t) for t in old["timesteps"]]
            self.evaluations_results = [list(r) for r in old["results"]]
            self.evaluations_length = [list(r) for r in old["ep_lengths"]]
            n = len(self.evaluations_timesteps)
            width = len(self.evaluations_results[0]) if n else 0
            self.evaluations_rms = (
                [list(r) for r in old["rms_position_error_mm"]]
                if "rms_position_error_mm" in old else [[np.nan] * width] * n
            )  # fmt: skip
            self.evaluations_wall = (
                [float(w) for w in old["wall_seconds"]] if "wall_seconds" in old else [np.nan] * n
            )
            finite = [w for w in self.evaluations_wall if np.isfinite(w)]
            self._wall_offset = finite[-1] if finite else 0.0
            if self.evaluations_results:
                self.best_mean_reward = float(np.max(np.mean(old["results"], axis=1)))
                scores = [self._score(i) for i in range(n)]
                finite = [x for x in scores if np.all(np.isfinite(x))]
                self.best_score = max(finite, default=None)
        if self._best_path is not None:
            Path(self._best_path).mkdir(parents=True, exist_ok=True)
        if self._on_new_best is not None:
            self._on_new_best.init_callback(self.model)

    def _score(self, i: int) -> tuple[float, ...]:
        """Evaluation ``i``'s score under ``keep_metric`` (tuples, higher is better).
        ``"rms_position_error"`` ranks survival first, the mean episode length, then the
        lowest mean RMS error: a failed episode's record is short and its error small until
        the fall, so on RMS alone a policy that falls at once would be kept (a from-scratch
        run kept its initial model that way)."""
        if self.keep_metric == "return":
            return (float(np.mean(self.evaluations_results[i])),)
        return (
            float(np.mean(self.evaluations_length[i])),
            -float(np.mean(self.evaluations_rms[i])),
        )

    def _on_training_start(self) -> None:
        super()._on_training_start()
        self._start = time.perf_counter()
        if not self._resume:
            self.num_timesteps = self.model.num_timesteps
            self.n_calls = 0  # 0 % eval_freq == 0: evaluate now
            self._on_step()

    def _log_success_callback(self, locals_, globals_) -> None:
        super()._log_success_callback(locals_, globals_)
        error = locals_["info"].get("tracking_error")
        if error is not None:
            i = locals_["i"]
            self._squares[i] += float(error) ** 2
            self._samples[i] += 1

    def _on_step(self) -> bool:
        n = self.eval_env.num_envs
        self._squares, self._samples = np.zeros(n), np.zeros(n)
        before = len(self.evaluations_timesteps)
        if self._seed is not None and self.eval_freq > 0 and self.n_calls % self.eval_freq == 0:
            self.eval_env.seed(self._seed)  # the same episodes at every evaluation
        result = super()._on_step()
        if self.log_path is not None and len(self.evaluations_timesteps) > before:
            with np.errstate(invalid="ignore", divide="ignore"):
                rms = 1e3 * np.sqrt(self._squares / self._samples)
            episodes = len(self.evaluations_results[-1])  # one episode per eval robot
            self.evaluations_rms.append([float(r) for r in rms[:episodes]])
            self.evaluations_wall.append(self._wall_offset + time.perf_counter() - self._start)
            extra = {"successes": self.evaluations_successes} if self.evaluations_successes else {}
            np.savez(
                self.log_path,
                timesteps=self.evaluations_timesteps,
                results=self.evaluations_results,
                ep_lengths=self.evaluations_length,
                rms_position_error_mm=self.evaluations_rms,
                wall_seconds=self.evaluations_wall,
                **extra,
            )
        if len(self.evaluations_timesteps) > before:
            score = self._score(-1)
            if self.best_score is None or score > self.best_score:
                self.best_score = score
                if self._best_path is not None:
                    self.model.save(Path(self._best_path) / "best_model")
                if self._on_new_best is not None:
                    result = self._on_new_best.on_step() and result
        return result


class SaveNormalizationCallback(BaseCallback):
    """On a new best model (``EvalCallback(callback_on_new_best=...)``): save the training
    env's ``VecNormalize`` statistics next to it, so the best model can be used."""

    def __init__(self, path) -> None:
        super().__init__()
        self.path = Path(path)

    def _on_step(self) -> bool:
        vec_normalize = self.model.get_vec_normalize_env()
        if vec_normalize is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            vec_normalize.save(str(self.path))
        return True
