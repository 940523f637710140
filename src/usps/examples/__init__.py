"""Runnable examples (`python -m usps.examples.<name>`); the tests run each one so that none can rot."""
