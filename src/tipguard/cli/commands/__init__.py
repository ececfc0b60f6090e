"""Sub-commands of the ``tipguard`` CLI, one module each (see ``tipguard.cli``)."""
