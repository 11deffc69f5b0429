"""Everything that compares this project with the paper (nothing here fits a model).

One concept per module, from the tracked runs to REPORT.md:

* :mod:`.runs` - the MLflow store read into one tidy frame (the only user of mlflow);
* :mod:`.stats` - which runs a table reads and how seeds are pooled;
* :mod:`.labels` - the paper's names and orders of plants, methods, figures;
* :mod:`.paper` - the paper's printed Tables 4-6 (package data);
* :mod:`.tables` - Tables 4-6 and the extras, pandas in, pandas out;
* :mod:`.formatting` - cells as text, Markdown, LaTeX, the written table files;
* :mod:`.agreement` - the four Tables 5-6 agreement rules and their verdicts;
* :mod:`.rules`, :mod:`.claims`, :mod:`.data_claims` - the paper's claims as rules;
* :mod:`.inputs`, :mod:`.report` - REPORT.md from the written tables and a template;
* :mod:`.figures` - Figs. 2-13 and the extra figures (frame in, Figure out);
* :mod:`.search` - the Δ0 table and CANM's interpretation search beside the printed values.

``nlsysid-replicate`` (:mod:`nlsysid.cli.replicate`) writes the files.
"""
