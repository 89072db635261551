"""The command-line programs: argument parsing around the library, one module each."""
