"""`carefulness bench`: graph latency and load (graph), DDS transport (transport), offline speed (offline),
the results and their table (report)."""
