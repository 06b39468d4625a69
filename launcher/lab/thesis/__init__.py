"""The thesis's claims, judged: for each figure of ch. 6 (and a few results of other sections) the
thesis's statement, a ``measure`` of our numbers computed now and a ``judge`` that turns them
into a verdict with its reason. ``swarm experiment thesis`` (:mod:`launcher.lab.experiments.thesis`)
runs the experiments and writes the report from :data:`claims.CLAIMS` and :data:`claims.SECTION_CLAIMS`.

- :mod:`.claim`: a claim, its finding, the verdicts, the tolerances of the computed tests;
- :mod:`.context`: the experiments' metrics and the computations several claims share;
- :mod:`.localization`, :mod:`.deployment`, :mod:`.coverage`: the claims of Secs. 6.1, 6.2, 6.3;
- :mod:`.sections`: results the thesis discusses outside ch. 6's figures;
- :mod:`.claims`: the table of every claim, in the report's order.
"""
