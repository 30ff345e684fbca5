"""The telepresence call: its sessions (session.py) and its media (media.py)."""
