#!/usr/bin/env python3
"""Checks that every folder of the sources includes only what docs/architecture.md says it knows.

usage: check_rooms.py REPO_ROOT [--self-test]

The rule is the table under "Rooms and their dependencies" in docs/architecture.md, read as it stands, so that the
document and the check cannot drift apart. A row's "folder" column names its folders in code spans (`server/`);
its "knows" column names, in code spans, the folders it may include besides its own, or says "nothing" or
"anything". A C++ file (.h, .hpp, .cpp, .cc, .cu, .cuh) belongs to the row of the longest folder that holds it; a
file in no row is reported. Each #include "..." (or <...>) that names a file under a top-level folder of the tree,
written from the root ("render/backend.h") or relative to the file ("../render/backend.h"), must name a folder of
the file's own row or one its row knows.

--self-test adds one forbidden include at a time to the files as read from the tree (and breaks the table in the
ways a careless edit would) and expects each to be reported, so that a check which can never fail does not pass
unnoticed.
"""
import os
import pathlib
import posixpath
import re
import sys

DOCUMENT = "docs/architecture.md"
HEADING = "Rooms and their dependencies"
CXX_SUFFIXES = (".h", ".hpp", ".cpp", ".cc", ".cu", ".cuh")
# Build trees and installed packages beside the sources are not sources.
SKIPPED_TOP = re.compile(r"^(build.*|out)$")
SKIPPED_ANY = {"node_modules"}
INCLUDE = re.compile(r'^\s*#\s*include\s*([<"])([^>"]+)[>"]')
CODE_SPAN = re.compile(r"`([^`]+)`")


class TableError(Exception):
    pass


class Row:
    def __init__(self, line_number, folders, knows):
        self.line_number = line_number
        self.folders = folders  # the row's own folders, each ending in "/"
        self.knows = knows  # folders it may include besides its own; None: anything

    def name(self):
        return ", ".join(self.folders)

    def knows_text(self):
        if self.knows is None:
            return "anything"
        return ", ".join(self.knows) if self.knows else "nothing but its own folders"


def parse_table(document_text, folder_exists):
    """The rows of the rooms table; TableError for a table this check cannot read as a rule."""
    lines = document_text.splitlines()
    start = next((i for i, line in enumerate(lines) if re.match(r"^#+\s+" + re.escape(HEADING) + r"\s*$", line)), None)
    if start is None:
        raise TableError(f'{DOCUMENT} has no heading "{HEADING}"')
    i = start + 1
    while i < len(lines) and not lines[i].startswith("|"):
        if lines[i].startswith("#"):
            raise TableError(f'{DOCUMENT}: no table under "{HEADING}"')
        i += 1
    table = []
    while i < len(lines) and lines[i].startswith("|"):
        table.append((i + 1, [cell.strip() for cell in lines[i].strip().strip("|").split("|")]))
        i += 1
    if len(table) < 3:
        raise TableError(f'{DOCUMENT}: the table under "{HEADING}" has no rows')
    header = [cell.lower() for cell in table[0][1]]
    if "folder" not in header or "knows" not in header:
        raise TableError(f"{DOCUMENT}:{table[0][0]}: the rooms table needs a 'folder' and a 'knows' column")
    folder_column, knows_column = header.index("folder"), header.index("knows")
    rows = []
    for line_number, cells in table[2:]:
        where = f"{DOCUMENT}:{line_number}"
        if len(cells) != len(header):
            raise TableError(f"{where}: {len(cells)} cells, the header has {len(header)}")
        folders = CODE_SPAN.findall(cells[folder_column])
        if not folders:
            raise TableError(f"{where}: the folder column names no folder in a code span")
        for folder in folders:
            if not folder.endswith("/"):
                raise TableError(f"{where}: `{folder}` in the folder column is not a folder (no trailing /)")
        knows_cell = cells[knows_column]
        knows = [span for span in CODE_SPAN.findall(knows_cell) if span.endswith("/")]
        if not knows:
            word = knows_cell.split(" ")[0].lower() if knows_cell else ""
            if word == "anything":
                knows = None
            elif word != "nothing":
                raise TableError(f'{where}: the knows column "{knows_cell}" names no folder in a code span and is '
                                 'not "nothing" or "anything"')
        for folder in folders + (knows or []):
            if not folder_exists(folder):
                raise TableError(f"{where}: `{folder}` is not a folder of the tree")
        rows.append(Row(line_number, folders, knows))
    seen = {}
    for row in rows:
        for folder in row.folders:
            if folder in seen:
                raise TableError(f"{DOCUMENT}:{row.line_number}: `{folder}` is also in the row of line {seen[folder]}")
            seen[folder] = row.line_number
    return rows


def row_of(path, rows):
    """The row whose longest folder holds path, or None."""
    best, best_length = None, -1
    for row in rows:
        for folder in row.folders:
            if path.startswith(folder) and len(folder) > best_length:
                best, best_length = row, len(folder)
    return best


def included_path(source, target, top_folders):
    """The tree path an include names, or None when it names nothing of the tree (a system or library header)."""
    if target.startswith("./") or target.startswith("../"):
        resolved = posixpath.normpath(posixpath.join(posixpath.dirname(source), target))
        if resolved.startswith("../"):
            return None
        return resolved
    if "/" not in target:
        return None  # beside the including file, or a system header
    return target if target.split("/", 1)[0] in top_folders else None


def check(rows, files, top_folders):
    """Every violation of the rule among files ({path: text}), as messages."""
    failures = []
    for path in sorted(files):
        row = row_of(path, rows)
        if row is None:
            failures.append(f"{path}: in no row of the rooms table ({DOCUMENT}, {HEADING})")
            continue
        if row.knows is None:
            continue
        for number, line in enumerate(files[path].splitlines(), start=1):
            match = INCLUDE.match(line)
            if not match:
                continue
            target = included_path(path, match.group(2), top_folders)
            if target is None or row_of(target, rows) is row:
                continue
            if any(target.startswith(folder) for folder in row.knows):
                continue
            failures.append(f"{path}:{number}: includes {target}, but {row.name()} knows {row.knows_text()} "
                            f"({DOCUMENT}:{row.line_number})")
    return failures


def read_tree(root):
    """The C++ files of the tree ({path: text}) and its top-level folders."""
    top_folders = {entry.name for entry in root.iterdir()
                   if entry.is_dir() and not entry.name.startswith(".") and not SKIPPED_TOP.match(entry.name)}
    files = {}
    for top in sorted(top_folders):
        for directory, subdirectories, names in os.walk(root / top):
            subdirectories[:] = sorted(d for d in subdirectories if not d.startswith(".") and d not in SKIPPED_ANY)
            for name in names:
                if name.endswith(CXX_SUFFIXES):
                    full = pathlib.Path(directory) / name
                    files[full.relative_to(root).as_posix()] = full.read_text(errors="replace")
    return files, top_folders


def self_test(root, document_text, files, top_folders):
    folder_exists = lambda folder: (root / folder).is_dir()
    rows = parse_table(document_text, folder_exists)
    baseline = set(check(rows, files, top_folders))
    problems = []

    def expect_reported(label, changed_files, needle):
        found = [f for f in set(check(rows, changed_files, top_folders)) - baseline if needle in f]
        if not found:
            problems.append(f"not reported: {label}")

    def expect_quiet(label, changed_files):
        new = set(check(rows, changed_files, top_folders)) - baseline
        if new:
            problems.append(f"reported although allowed: {label}: {sorted(new)[0]}")

    def with_line(path, line):
        changed = dict(files)
        changed[path] = files[path] + "\n" + line + "\n"
        return changed

    all_folders = [folder for row in rows for folder in row.folders]
    for row in rows:
        own = sorted(p for p in files if row_of(p, rows) is row)
        if not own or row.knows is None:
            continue
        path = own[0]
        forbidden = next((f for f in all_folders
                          if row_of(f, rows) is not row and not any(f.startswith(k) for k in row.knows)), None)
        if forbidden is not None:
            expect_reported(f"{path} including {forbidden}", with_line(path, f'#include "{forbidden}x.h"'),
                            f"{path}:")
            expect_reported(f"{path} including <{forbidden}x.h>", with_line(path, f"#include <{forbidden}x.h>"),
                            f"{path}:")
            relative = posixpath.relpath(forbidden + "x.h", posixpath.dirname(path))
            expect_reported(f'{path} including "{relative}"', with_line(path, f'#include "{relative}"'), f"{path}:")
        for known in row.knows:
            expect_quiet(f"{path} including {known}", with_line(path, f'#include "{known}x.h"'))
        expect_quiet(f"{path} including its own folder", with_line(path, f'#include "{row.folders[0]}x.h"'))
        expect_quiet(f"{path} including a library header", with_line(path, "#include <nlohmann/json.hpp>"))

    # The rule of the issue that started this check, spelt out: the transport includes no renderer.
    server = sorted(p for p in files if p.startswith("server/"))
    if server:
        expect_reported("server/ including render/backend.h",
                        with_line(server[0], '#include "render/backend.h"'), server[0] + ":")
    stray = dict(files)
    stray["docs/stray.cpp"] = '#include "render/backend.h"\n'
    expect_reported("a C++ file in no row", stray, "docs/stray.cpp: in no row")

    def expect_table_refused(label, old, new):
        if old not in document_text:
            problems.append(f"self-test out of date: the table has no {old!r}")
            return
        try:
            parse_table(document_text.replace(old, new, 1), folder_exists)
            problems.append(f"table accepted although {label}")
        except TableError:
            pass

    expect_table_refused("a knows cell is prose", "| `session/`, `protocol/` |", "| session, protocol |")
    expect_table_refused("a known folder does not exist", "| `session/`, `protocol/` |", "| `sessions/`, `protocol/` |")
    expect_table_refused("a folder is in two rows", "| `render/view/` |", "| `render/volume/` |")
    expect_table_refused("the heading is renamed", "## " + HEADING, "## Rooms")

    for problem in problems:
        print("self-test:", problem)
    if problems:
        return 1
    print(f"self-test: every break reported ({len(rows)} rows)")
    return 0


def main(argv):
    if len(argv) < 2:
        print(__doc__.strip().splitlines()[2], file=sys.stderr)
        return 2
    root = pathlib.Path(argv[1]).resolve()
    document_text = (root / DOCUMENT).read_text()
    files, top_folders = read_tree(root)
    if "--self-test" in argv:
        return self_test(root, document_text, files, top_folders)
    try:
        rows = parse_table(document_text, lambda folder: (root / folder).is_dir())
    except TableError as error:
        print(error)
        return 1
    failures = check(rows, files, top_folders)
    for failure in failures:
        print(failure)
    if failures:
        print(f"{len(failures)} include(s) against the rooms table")
        return 1
    print(f"{len(files)} files in {len(rows)} rooms: every include is one its room knows")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
