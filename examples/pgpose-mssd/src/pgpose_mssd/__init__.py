"""Example third-party pgpose plugin: the MSSD pose error metric."""
