"""The datasets on this machine: the datasets root (``MINARI_DATASETS_PATH``), each id's state there (absent, ok or
broken, without reading every dataset's metadata), the temporary folders of writers that died, a published dataset
downloaded when asked, and a stored one opened with an error that names the fix. Nothing here builds a recipe or
resolves an id (:mod:`.ids` does)."""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import socket
import warnings
from typing import Any

import minari
from minari import MinariDataset

from sb3_offline.datasets.checks import DatasetError
from sb3_offline.datasets.references import NAMESPACE
from sb3_offline.files import pid_alive, writer_pid


class DatasetNotFoundError(DatasetError, FileNotFoundError):
    """A dataset id that is neither on disk nor one of this project's recipes."""


def list_local_ids() -> list[str]:
    return sorted(minari.list_local_datasets().keys())


def local_datasets() -> dict[str, dict[str, Any]]:
    """The datasets on disk, by id: ``env`` (its env id, if recorded), ``transitions`` and ``episodes`` (from their
    metadata; no data read)."""
    out = {}
    for dataset_id, metadata in sorted(minari.list_local_datasets().items()):
        spec = metadata.get("env_spec")
        env = getattr(spec, "id", None)
        if env is None and isinstance(spec, str):
            with contextlib.suppress(ValueError, TypeError):
                env = json.loads(spec).get("id")
        out[dataset_id] = {"env": env, "transitions": metadata.get("total_steps"), "episodes": metadata.get("total_episodes")}
    return out


def datasets_root() -> str:
    return os.environ.get("MINARI_DATASETS_PATH", os.path.join(os.path.expanduser("~"), ".minari", "datasets"))


def dataset_folder(dataset_id: str) -> str:
    return os.path.join(datasets_root(), dataset_id)


def _metadata_problem(dataset_id: str) -> str | None:
    """Why the dataset's ``metadata.json`` cannot be read, or ``None`` when it reads as a JSON object."""
    path = os.path.join(dataset_folder(dataset_id), "data", "metadata.json")
    try:
        with open(path) as f:
            content = json.load(f)
    except FileNotFoundError:
        return f"{path} is missing"
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        return f"{path} is not valid JSON ({e})"
    if not isinstance(content, dict):
        return f"{path} does not hold a JSON object"
    return None


def _holds_files(folder: str) -> bool:
    return any(files for _, _, files in os.walk(folder))


def dataset_state(dataset_id: str) -> str:
    """``"absent"`` (no folder, or one without any file), ``"ok"`` (its metadata reads) or ``"broken"``."""
    recover_interrupted_writes()
    folder = dataset_folder(dataset_id)
    if not os.path.isdir(folder) or not _holds_files(folder):
        return "absent"
    return "ok" if _metadata_problem(dataset_id) is None else "broken"


def dataset_exists(dataset_id: str) -> bool:
    """Whether ``dataset_id`` is on disk and its metadata reads, without reading every local dataset's metadata."""
    return dataset_state(dataset_id) == "ok"


def fix_hint(dataset_id: str) -> str:
    if dataset_id.startswith(f"{NAMESPACE}/"):
        return (
            f"rebuild it with make_dataset({dataset_id!r}, overwrite=True) or "
            f"`sb3-offline collect --recipe --dataset-id {dataset_id} --overwrite`"
        )
    if dataset_id.split("/")[0] in ("mujoco", "D4RL", "minigrid", "atari"):
        return f"download it again where a network is available: `minari download {dataset_id} --force`"
    return "collect it again with overwrite=True (or `sb3-offline collect ... --overwrite`), or delete the folder"


def corrupt_dataset_error(dataset_id: str, problem: str) -> DatasetError:
    """The error of a dataset whose files are damaged: the id, the file and what to do."""
    return DatasetError(
        f"Dataset {dataset_id!r} at {dataset_folder(dataset_id)} cannot be read: {problem}. To fix it, "
        f"{fix_hint(dataset_id)}."
    )


def check_not_broken(dataset_id: str, overwrite: bool, state: str | None = None) -> None:
    """Refuse to write over a folder that holds data but does not load, unless ``overwrite``."""
    if not overwrite and (state or dataset_state(dataset_id)) == "broken":
        raise DatasetError(
            f"Dataset folder {dataset_folder(dataset_id)} holds files but does not load "
            f"({_metadata_problem(dataset_id)}): it is kept as it is. Pass overwrite=True to replace it, or move it away."
        )


def recover_interrupted_writes() -> list[str]:
    """Clean the temporary folders of dataset writers that died (see ``write_dataset``).

    A writer killed between moving the old dataset aside and moving the new one in left the old one in its temporary
    folder: it is moved back when its place is still empty. Returns the ids restored.
    """
    root = datasets_root()
    restored = []
    try:
        entries = os.listdir(root)
    except (FileNotFoundError, NotADirectoryError):
        return restored
    for entry in entries:
        pid = writer_pid(entry)
        if not entry.startswith(".tmp-") or pid is None or pid_alive(pid):
            continue
        tmp = os.path.join(root, entry)
        replaced = os.path.join(tmp, "replaced")
        try:
            with open(os.path.join(tmp, "target.json")) as f:
                target = json.load(f)["dataset_id"]
            if os.path.isdir(replaced) and not os.path.exists(dataset_folder(target)):
                os.replace(replaced, dataset_folder(target))
                restored.append(target)
        except (OSError, ValueError, KeyError, TypeError) as e:
            if os.path.isdir(replaced):
                warnings.warn(f"{tmp} holds a dataset a killed writer moved aside; it could not be put back ({e}).")
                continue
        shutil.rmtree(tmp, ignore_errors=True)
    return restored


# Exceptions of the HTTP stacks Minari's remotes use (requests, urllib3, httpx, huggingface_hub, google-cloud): a
# failure of one of them during a download means the server could not be reached (or answered with an error).
_NETWORK_ERROR_NAMES = frozenset(
    {
        "ConnectError", "ConnectTimeout", "ConnectionError", "HTTPError", "HTTPException", "HTTPStatusError",
        "MaxRetryError", "NetworkError", "NewConnectionError", "ProtocolError", "ProxyError", "ReadTimeout",
        "RemoteDisconnected", "RequestError", "RequestException", "RetryError", "SSLError", "Timeout",
        "TimeoutException", "TransportError", "URLError", "OfflineModeIsEnabled",
    }
)


_NETWORK_MODULES = frozenset({"requests", "urllib3", "httpx", "httpx2", "httpcore", "huggingface_hub", "google", "aiohttp"})


def is_network_error(error: BaseException) -> bool:
    """Whether an exception (or one it was raised from) is a failure to reach or hear from a server."""
    seen = set()
    while error is not None and id(error) not in seen:
        seen.add(id(error))
        if isinstance(error, (ConnectionError, TimeoutError, socket.gaierror, socket.herror)):
            return True
        if type(error).__module__.split(".")[0] in _NETWORK_MODULES:
            return True
        if any(cls.__name__ in _NETWORK_ERROR_NAMES for cls in type(error).__mro__):
            return True
        error = error.__cause__ or error.__context__
    return False


def download_dataset(dataset_id: str) -> MinariDataset:
    """Fetch ``dataset_id`` from Minari's server into ``MINARI_DATASETS_PATH`` (``minari.load_dataset(id,
    download=True)``) and open it.

    :raises DatasetError: the server could not be reached (what to do instead: copy the dataset folder into
        ``MINARI_DATASETS_PATH``, or run ``minari download <id>`` where a network is available), or Minari refused
        the id (not on the server, or no version compatible with the installed Minari).
    """
    try:
        return minari.load_dataset(dataset_id, download=True)
    except Exception as e:
        root = datasets_root()
        if is_network_error(e):
            raise DatasetError(
                f"Dataset {dataset_id!r} is not on disk under {root} and Minari's server could not be reached to "
                f"download it ({type(e).__name__}: {e}). To get it: on a machine with a network run "
                f"`minari download {dataset_id}`, then copy its folder (<datasets root>/{dataset_id}) into "
                f"MINARI_DATASETS_PATH here ({os.path.join(root, dataset_id)}); or point MINARI_DATASETS_PATH at a "
                "folder that already holds it."
            ) from e
        if isinstance(e, ValueError):  # Minari's refusals: unknown id, no compatible version
            raise DatasetNotFoundError(f"Dataset {dataset_id!r} could not be downloaded: {e}") from e
        raise


def open_stored(dataset: str | MinariDataset, download: bool = False, missing_hint: str = "") -> MinariDataset:
    """A :class:`MinariDataset` that is on disk (or, with ``download``, fetched from Minari's server), or as given.
    Builds nothing: ids are resolved, recipes included, by :func:`sb3_offline.datasets.ids.open_dataset`.

    :param missing_hint: a line added to the error for an id that is not on disk (the resolver names its recipes).
    """
    if isinstance(dataset, MinariDataset):
        return dataset
    if not isinstance(dataset, str):
        raise TypeError(f"dataset must be a Minari dataset id or a MinariDataset, not {type(dataset).__name__}")
    state = dataset_state(dataset)
    if state == "broken":
        raise corrupt_dataset_error(dataset, _metadata_problem(dataset) or "its metadata does not read")
    if state == "absent":
        if download:
            return download_dataset(dataset)
        local = list_local_ids()
        listed = ", ".join(local) if len(local) <= 5 else f"{len(local)} datasets"  # more: the hint names the nearest
        raise DatasetNotFoundError(
            f"Dataset {dataset!r} is not on disk under {datasets_root()}.\n"
            f"Local datasets: {listed or '(none)'}.\n"
            + (f"{missing_hint}\n" if missing_hint else "")
            + "Make your own with `sb3_offline.datasets.collect_dataset(...)` or `sb3-offline collect`, "
            "or fetch a published one where a network is available with `minari download <id>` "
            "(or load it with download=True)."
        )
    try:
        return minari.load_dataset(dataset, download=False)
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as e:  # Minari's errors on damaged files
        raise corrupt_dataset_error(dataset, f"{type(e).__name__}: {e}") from e
