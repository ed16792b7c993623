"""inverse: recovering water surfaces from caustic images (builds on jaxcaustics)."""
