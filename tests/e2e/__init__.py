"""Browser tests of the operator console (Playwright, Chromium)."""
