"""``xperience bench`` and ``xperience sweep``: the studies (:mod:`app.bench.studies`, one module each) and the campaign
executor they run on (:mod:`app.bench.campaign`).

This package file imports nothing, so that a campaign's worker process imports only the executor
and the one study whose tasks it runs.
"""
