"""`bench campaign`: the dissertation's robustness study (Table 7.1) as a tool, and falsification.

    plan = prepare(scenario="damper", uncertainty="table-7.1", samples=1000, seed=0, out=DIR)
    run_campaign(plan)      # N seeded samples of the box: campaign.json, the table, plots, worst/
    run_search(plan)        # the failing point nearest the nominal: search.json, falsified.toml

Modules: `uncertainty` (the file format, table-7.1, the box about a scenario), `sampling`
(sample i from (seed, i) alone), `samples` (one sample as a row; the rerun command line),
`engines` (local process pool, Ray), `plan` (every input checked before work), `study` (the
campaign), `search` (differential evolution), `report` and `stats` (pass rate, Clopper-Pearson
interval, worst samples), `table` (Parquet, CSV), `plots`, `progress`, `cli`. docs/campaign.md.
"""
