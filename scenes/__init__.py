"""The shipped scenes (this folder is installed as the package ``taichi_snow.scenes``: see
pyproject.toml's package-dir). Data only; this file makes it a regular package, which setuptools'
editable install maps (its finder finds no namespace package mapped outside its parent's folder)."""
