"""The paper-reproduction studies as library code: scenarios, measurements, computed verdicts and
reports of ``studies/paper_smib.py`` (:mod:`.smib`, :mod:`.smib_report`: Section IV of the paper
with PH-LVOC on ``paper-smib``) and ``studies/ph15_smib.py`` (:mod:`.ph15`, :mod:`.ph15_report`: the
[15] controller ``ph15`` on the same case); :mod:`.common` holds what both use.  The study scripts
only run these and write the files.
"""
