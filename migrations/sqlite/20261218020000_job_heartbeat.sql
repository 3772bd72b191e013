-- Several servers on one database (issue 18): the server running a job writes its name and
-- a heartbeat every few seconds; a job `running` with an old heartbeat lost its worker (a
-- crash, a kill, a lost network) and any server queues it again.
ALTER TABLE jobs ADD COLUMN worker TEXT;
ALTER TABLE jobs ADD COLUMN heartbeat_at TEXT;
