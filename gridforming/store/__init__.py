"""HDF5 store of simulation runs: one file holds many :class:`~gridforming.results.Run`.

API: :func:`write_run` appends a run, :func:`open_run` reads one back
bit-identically, :func:`list_runs` gives one summary row per run.
:func:`check_writable` tells before a simulation whether its run can be written (missing or
unwritable directory, foreign or locked file, duplicate run id), and :func:`save_or_recover`
(used by :meth:`Run.save <gridforming.results.Run.save>`) writes a run and, if that fails, puts
it into a recovery file next to the target (``<name>.recovered-<run_id>.h5``) whose path the error
names.

Layout
------
The root carries the attributes ``format = "gridforming-runs"`` and
``format_version = 1``.  Each run is the group ``/runs/<run_id>`` with

* datasets ``t`` (nt,), ``x`` (nt, nx) and ``signals`` (nt, nsig, nconv),
  chunked along time and gzip-compressed (level 4, with shuffle);
  ``state_names``, ``state_units``, ``signal_names``, ``signal_units``
  (UTF-8 string datasets) and ``params`` (the controller parameters);
* the group ``case``: :meth:`Case.to_dict` as nested groups of datasets
  (complex arrays in h5py's native compound layout);
* attributes ``run_id``, ``status``, ``message``, ``wall_time_s``,
  ``created`` (ISO 8601, UTC), ``gridforming_version``, ``git_commit``,
  ``case_name`` and JSON strings ``controllers_json``, ``param_names_json``,
  ``events_json``, ``solver_json``, ``stats_json``, ``meta_json`` and
  ``case_meta_json`` (see :class:`RunJSONEncoder`); ``complete = True`` is
  set last.

Every dataset and group written from a Python value carries an attribute
``gf_kind`` saying what it was (array, list or tuple of str, str, Python or
numpy scalar, dict, JSON) so that :func:`open_run` gives back the same
types and values: arrays keep dtype, shape and bytes (NaN payloads
included).

Crash safety
------------
A run is first written into a hidden group ``/runs/.incomplete-<id>-<uuid>``,
the file is flushed, the group is moved to ``/runs/<id>`` and the attribute
``complete = True`` is set as the very last step, then the file is flushed
again.  Readers treat a run as existing only when its group is not hidden and
has ``complete = True``; :func:`list_runs` reports other run groups with
``complete=False`` and :func:`open_run` refuses them.  If writing raises, the
partial group is deleted again (and, with ``overwrite=True``, the previous run
of that id is put back).

On top of that, the file itself is protected by *copy-then-replace*: a new
store, or an existing one of at most :data:`COPY_REPLACE_MAX_BYTES`, is
copied to a temporary file ``.<name>.tmp-<uuid>`` in the same directory, the
run is appended to the copy, the copy is fsync'ed and atomically renamed over
the original (``os.replace``).  A crash at any moment - an exception, a kill,
a power loss - therefore leaves either the old file untouched or the new file
with the run complete; at worst a stray ``.tmp-`` file is left behind.

Stores larger than :data:`COPY_REPLACE_MAX_BYTES` are appended to in place
(copying them for every run would be too slow).  Then only the group-move
scheme protects: no half-written run ever reads as complete and existing runs
are never rewritten, but HDF5 has no journal, so a hard kill or power loss
*while the library writes* can in rare cases damage the file's metadata.

Ctrl-C (SIGINT) during the short commit step (the group move and ``complete`` flag in place, or
the fsync and rename of the copy) is deferred until the store is consistent and then raised as
:class:`KeyboardInterrupt` saying that the run was saved; during the (possibly long) writing of
the data it stops the write at once and leaves the store unchanged.  The deferral needs the main
thread (signal handlers can only be set there); elsewhere SIGINT is not delivered anyway.

The store assumes a single writer at a time (two concurrent writers in
copy-then-replace mode would lose one of the runs).  HDF5 locks a file that a process has
open: a store held open by another process is reported as "in use by another process".
Replaced or deleted runs leave dead space in files written in place.

Code by job: :mod:`.codec` (values <-> JSON and HDF5), :mod:`.files` (opening and checking
stores, locks, run groups), :mod:`.writing` (:func:`write_run`, the crash-safe commit, Ctrl-C),
:mod:`.recovery` (:func:`check_writable`, :func:`save_or_recover`) and :mod:`.reading`
(:func:`open_run`, :func:`list_runs`); every public name is importable from here.
"""

from __future__ import annotations

__all__ = [
    "COPY_REPLACE_MAX_BYTES",
    "FORMAT",
    "FORMAT_VERSION",
    "RunJSONEncoder",
    "check_writable",
    "json_dumps",
    "json_loads",
    "list_runs",
    "open_run",
    "recovery_path",
    "save_or_recover",
    "write_run",
]

#: Stores up to this size are updated by copy-then-replace, larger ones in place.
COPY_REPLACE_MAX_BYTES = 256 * 2**20

from .codec import RunJSONEncoder, json_dumps, json_loads  # noqa: E402
from .files import FORMAT, FORMAT_VERSION  # noqa: E402
from .reading import list_runs, open_run  # noqa: E402
from .recovery import check_writable, recovery_path, save_or_recover  # noqa: E402
from .writing import write_run  # noqa: E402
