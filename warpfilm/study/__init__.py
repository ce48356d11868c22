"""Parameter studies and ensembles on Dask (``warpfilm study``), docs/studies.md.

A *study file* (TOML) names a base scene, overrides, axes (lists, linear or log ranges;
their product or a zip), replicas (seeds, written to ``dynamics.seed``), and which
observables to collect when. ``load_study`` validates it and expands it into *points*: one
complete scene (a dict, as a scene file would hold it) per axis combination × replica,
each named by a hash of its resolved scene (every field that reaches the simulation, defaults
filled in: ``spec.point_id``), so a changed default is a new point and the old one is stale
(kept, named by ``warpfilm study``; ``workspace``). ``run_study`` runs the points that are not done on a Dask
cluster (a ``LocalCluster`` by default, any scheduler with ``scheduler=``) into a workspace:

    DIR/study.toml            the study as given          DIR/study.json   where it came from
    DIR/points/<hash>/        one per point: scene.toml (the scene as run), resolved.json,
                              run.h5, status.json, observables.json, log.txt
    DIR/results.parquet       the tidy table (one row per point × time), also results.csv

Only small results travel: the run file stays where the worker wrote it. Re-running skips
done points and resumes interrupted ones from their checkpoints; a failing point records
its error and the others go on.

Modules: ``spec`` (study files → points), ``point`` (one point on a worker: run, resume,
observe), ``status`` (a point's status file), ``workspace`` (its files and ``--status``),
``run`` (Dask: cluster, submission, progress), ``table`` (Parquet/CSV), ``stats`` (t
intervals), ``report`` (figures).
"""
from __future__ import annotations

from .point import _break_foreign_lock, observe_run, run_point  # noqa: F401
from .report import report
from .run import StudyResult, gpu_count, local_cluster, run_study
from .spec import (  # noqa: F401
                   HEARTBEAT_S,
                   OBSERVABLES,
                   STALE_S,
                   Axis,
                   Point,
                   Study,
                   builtin_studies,
                   load_study,
                   point_id,
                   scene_toml,
                   studies_dir,
)
from .stats import diff_ci, mean_ci, t_cdf, t_quantile
from .status import effective_state, read_status  # noqa: F401
from .table import read_table, table_rows, write_table
from .workspace import format_status, open_workspace, prepare_workspace, status_table

__all__ = ["Axis", "OBSERVABLES", "Point", "Study", "StudyResult", "builtin_studies", "diff_ci", "effective_state",
           "format_status", "gpu_count", "load_study", "local_cluster", "mean_ci", "observe_run", "open_workspace",
           "point_id", "prepare_workspace", "read_status", "read_table", "report", "run_point", "run_study",
           "scene_toml", "status_table", "studies_dir", "t_cdf", "t_quantile", "table_rows", "write_table"]
