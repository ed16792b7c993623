"""Tests of jaxcaustics and inverse: a package, so every test imports its helpers as ``from tests.helpers import ...``."""
