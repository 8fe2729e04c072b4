"""Object loaders, the built-in object library, renderers and sample generation."""
