"""Stage 6, report: figures, the avatar and its viewer and glTF, for people and other tools."""
