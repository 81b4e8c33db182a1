"""Configuration shared by every subcommand: flags, else environment variables, else defaults.

`NACRELAB_DATA_DIR` (registry, results, caches), `REDIS_URL`, `DATABASE_URL` mean the same thing
for `serve`, `worker`, `user add`, `simulate`, so that they agree on one installation. The rules are
the service boundary's (`contract.config`), which the API and the workers read too.
"""

from contract.config import DEFAULT_DATA_DIR, DEFAULT_REDIS_URL, data_dir, database_url, redis_url

__all__ = ["DEFAULT_DATA_DIR", "DEFAULT_REDIS_URL", "data_dir", "database_url", "redis_url"]
