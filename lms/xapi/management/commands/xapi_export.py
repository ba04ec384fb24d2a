"""``manage.py xapi_export --out FILE [--organisation NAME|ID]``: the kept statements as a JSON array."""

from __future__ import annotations

import json
from pathlib import Path

from django.core.management.base import BaseCommand, CommandError

from lms.accounts.models import Organisation
from lms.xapi.selectors import xapi_statements_for_export


class Command(BaseCommand):
    help = "Write the kept xAPI statements to FILE as a JSON array (docs/xapi.md)."

    def add_arguments(self, parser) -> None:
        parser.add_argument("--out", required=True, help="the file to write ('-' for standard output)")
        parser.add_argument("--organisation", help="only this organisation's statements: its name or id")

    def handle(self, *args, out: str, organisation: str | None, **options) -> None:
        chosen = None
        if organisation is not None:
            matches = Organisation.objects.filter(name=organisation)
            if organisation.isdigit():
                matches = matches | Organisation.objects.filter(pk=int(organisation))
            if matches.count() != 1:
                raise CommandError(f"There is no organisation {organisation!r}.")
            chosen = matches.get()
        statements = [row.statement for row in xapi_statements_for_export(organisation=chosen)]
        text = json.dumps(statements, indent=2, ensure_ascii=False) + "\n"
        if out == "-":
            self.stdout.write(text, ending="")
            return
        path = Path(out)
        if not path.parent.is_dir():
            raise CommandError(f"The folder {path.parent} does not exist.")
        # Written beside the target and renamed: a failed export leaves no half-written file.
        partial = path.with_name(f".{path.name}.partial")
        partial.write_text(text, encoding="utf-8")
        partial.replace(path)
        self.stderr.write(f"Wrote {len(statements)} statements to {path}.")
