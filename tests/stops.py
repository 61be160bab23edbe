"""Stopping a run right after one of its checkpoints, as a kill would, in the test's own process."""

from __future__ import annotations


def stop_after_checkpoint(monkeypatch, group: bool = False, step: int | None = None, saved: list | None = None):
    """Make the runner's checkpoint writer (:func:`save_checkpoint`, or with ``group`` :func:`save_group_checkpoint`)
    raise once it has written the checkpoint of ``step`` (``None``: its first); returns the exception's class.
    ``saved``: a list that gets the step of each checkpoint written. ``monkeypatch.undo()`` puts the writer back."""
    from sb3_offline.experiments import checkpoint

    class Stopped(Exception):
        pass

    name = "save_group_checkpoint" if group else "save_checkpoint"
    real = getattr(checkpoint, name)

    def save_then_stop(folder, model, *args):
        real(folder, model, *args)
        now = (model[0] if group else model).num_timesteps
        if saved is not None:
            saved.append(now)
        if step is None or now == step:
            raise Stopped

    monkeypatch.setattr(checkpoint, name, save_then_stop)
    return Stopped
