# server: filled in as the part is built.
