"""The durable job queue: states and records (:mod:`~app.jobs.models`), the SQLite store
(:mod:`~app.jobs.store`), the queue's policy (:mod:`~app.jobs.queue`), the job manager thread
(:mod:`~app.jobs.manager`), its warm planning processes (:mod:`~app.jobs.runner`), one job's run
(:mod:`~app.jobs.pipeline`) and their process plumbing (:mod:`~app.jobs.procs`).

May import: :mod:`app.core` and the planner; never the request schemas, the services, the HTTP
layer or a web framework (a test enforces it).
"""
