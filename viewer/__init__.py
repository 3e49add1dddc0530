"""The replay page: a shift you can watch, from a trace or from the live state of the service."""
