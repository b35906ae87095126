"""Report writers of the campaign server: CSV, ASAM MDF 4 and PDF, plus the Section 6.2
model validation of a stored run.

Every writer reads a frozen :class:`RunRecord` / :class:`CampaignRecord` (``record``) and
streams the run's samples chunk by chunk, so a 1 h run (1.8 M samples) costs bounded memory.
"""

from server.reports.csv import campaign_csv, run_csv
from server.reports.mf4 import write_run_mf4
from server.reports.pdf import write_campaign_pdf, write_run_pdf
from server.reports.record import CampaignRecord, ChunkSource, CriterionResult, RunRecord
from server.reports.validation import validate_run

__all__ = [
    "CampaignRecord",
    "ChunkSource",
    "CriterionResult",
    "RunRecord",
    "campaign_csv",
    "run_csv",
    "validate_run",
    "write_campaign_pdf",
    "write_run_mf4",
    "write_run_pdf",
]
