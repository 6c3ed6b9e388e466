"""Plug-in agents for ``sar-pz bench paper --arms package.module:make`` (run from the repository root)."""
