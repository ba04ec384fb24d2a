#!/usr/bin/env bash
# Extract, merge and compile SOE's translation catalogues (docs/languages.md): the LMS's
# (locale/LANG/LC_MESSAGES/django.po and djangojs.po, by Django's makemessages) and the
# simulator's (simulator/locale/LANG/LC_MESSAGES/soe.po, by xgettext), then every .mo beside
# its .po. Run it after changing a marked string, translate what it left empty in the .po
# files, and run it again; commit the .po and .mo files together (the tests check that each
# .mo holds what its .po says). Needs GNU gettext (the Debian package gettext).
source "$(dirname "$0")/setup.sh"
soe_setup ""
soe_apt gettext msgfmt

export DEBUG=${DEBUG:-1}
LANGUAGES=(sv)
IGNORED=(--ignore=.venv --ignore=var --ignore=tests --ignore=bench --ignore=docs --ignore=deploy
         --ignore=simulator --ignore=build --ignore='*.egg-info')

for lang in "${LANGUAGES[@]}"; do
    python manage.py makemessages -l "$lang" --no-obsolete --no-location "${IGNORED[@]}"
    python manage.py makemessages -d djangojs -l "$lang" --no-obsolete --no-location "${IGNORED[@]}"
done

POT=simulator/locale/soe.pot
mkdir -p simulator/locale
# The simulator's own strings (of the files git knows: add a new module first): _()/gettext()
# translate at once, N_() only marks.
git ls-files 'simulator/*.py' | sort | xgettext --language=Python --from-code=UTF-8 --no-location \
    --keyword=_ --keyword=N_ --keyword=gettext --keyword=ngettext:1,2 \
    --package-name=SOE --output="$POT" --files-from=-
for lang in "${LANGUAGES[@]}"; do
    po="simulator/locale/$lang/LC_MESSAGES/soe.po"
    mkdir -p "$(dirname "$po")"
    if [ -f "$po" ]; then
        msgmerge --quiet --update --backup=none --no-fuzzy-matching --no-location "$po" "$POT"
        msgattrib --no-obsolete --output-file="$po" "$po"
    else
        msginit --no-translator --locale="$lang" --input="$POT" --output-file="$po"
    fi
done
rm -f "$POT"

# Every .mo from its .po (the LMS's and the simulator's alike).
for po in locale/*/LC_MESSAGES/*.po simulator/locale/*/LC_MESSAGES/*.po; do
    msgfmt --check --output-file="${po%.po}.mo" "$po"
done
