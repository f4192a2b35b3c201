# app: filled in as the part is built.
