"""Expert demonstrations as Minari datasets (issue 20, item 1): `record_dataset` runs a controller
of the benchmark over scenarios, conditions and seeds and stores every step -- observation, the
action the env applied, reward, termination, and per-step infos with the MPC's plan -- as one
Minari dataset; ``wl-data record | info`` is its command line. Load one with
``minari.load_dataset(dataset_id)`` (datasets live in ``$MINARI_DATASETS_PATH``, by default
``~/.minari/datasets``)."""

from baselines.data.record import INFO_KEYS, record_dataset

__all__ = ["INFO_KEYS", "record_dataset"]
