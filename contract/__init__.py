"""The service boundary: what the API (`backend/`) and the workers (`worker/`) agree on, in one place.

Both sides import this package and neither imports the other, so a change to the boundary is made
once. It is light (the standard library, `engine.paths` for the data-directory rule, kombu only
inside `tasks.celery_conf`, httpx only in `http_retry`, which only the two HTTP clients import): the
API process and the worker's prefork parent import it without Numba. docs/CONTRACTS-internal.md
describes the boundary in prose.

- `contract.config`: where an installation keeps its state (data directory, Redis, registry URL).
- `contract.jobfiles`: the data directory's layout (`JobFiles`), the spec and outcome files.
- `contract.atomic`: `atomic_write`, the one way a file at the boundary is written.
- `contract.redis_schema`: Redis key names and the progress hash's encoding.
- `contract.states`: job states; `TERMINAL`, the ones an outcome file holds.
- `contract.tasks`: the Celery task name, its queue, time limits and the shared broker options.
- `contract.http_retry`: the retry and backoff policy of the two HTTP clients of the API (the Python
  client `nacrelab.client`, the remote worker's `worker.api_client`).
- `contract.table`: a study as a table (one row per job, the summary flattened), for the API's
  `table.csv` / `table.json` and so for the Python client's `Study.table()`.
"""
