"""Open Badges: a certificate's credential verifies; any change to it, a foreign key, a revocation,
its dates or an undefined term make it fail, each for a reason said in words; key rotation keeps
old credentials verifiable; the contexts never come from the network; the downloads are scoped
like the PDF; the public check page says what it found."""

from __future__ import annotations

import copy
import gzip
import json
import re
import socket
import stat
from datetime import timedelta
from pathlib import Path
from typing import Any

import pytest
from django.core.cache import caches
from django.core.files.uploadedfile import SimpleUploadedFile
from django.core.management import call_command
from django.urls import reverse
from django.utils import timezone
from nacl.signing import SigningKey as Ed25519Key

from lms.badges.credentials import certificate_credential, credential_verify
from lms.badges.issuer import did_document, issuer_did
from lms.badges.loader import (
    CREDENTIALS_V2,
    OPEN_BADGES_V3,
    ContextRefused,
    offline_loader,
    terms_dropped,
)
from lms.badges.models import STATUS_LIST_SIZE, SigningKey
from lms.badges.multibase import (
    base58btc_decode,
    base58btc_encode,
    ed25519_multikey,
    multibase_base58btc_decode,
    multibase_base64url_decode,
)
from lms.badges.proofs import proof_add
from lms.badges.status import encoded_list_bit
from lms.certification import ratelimit
from lms.certification.models import Certificate
from lms.certification.services import certificate_issue_if_complete, certificate_revoke
from tests.lms.certification_helpers import complete

pytestmark = pytest.mark.django_db

SCHEMA = Path(__file__).resolve().parents[2] / "lms" / "badges" / "contexts" / "ob_v3p0_achievementcredential_schema.json"


@pytest.fixture(autouse=True)
def _own_keys_and_counts(settings, tmp_path):
    """Each test signs with keys of its own and starts with no lookups counted."""
    settings.BADGES_KEY_DIR = tmp_path / "badge-keys"
    settings.SOE_PUBLIC_URL = "https://lms.example.com"
    caches[ratelimit.CACHE_ALIAS].clear()
    yield
    caches[ratelimit.CACHE_ALIAS].clear()


@pytest.fixture
def certificate(world) -> Certificate:
    complete(world.a)
    issued = certificate_issue_if_complete(student=world.a.student, course=world.a.course)
    assert issued is not None
    return issued


@pytest.fixture
def credential(certificate) -> dict[str, Any]:
    return certificate_credential(certificate)


def leaves(node: Any, path: tuple = ()) -> list[tuple]:
    """The path of every string, number and boolean in ``node``."""
    if isinstance(node, dict):
        return [found for key, value in node.items() for found in leaves(value, (*path, key))]
    if isinstance(node, list):
        return [found for index, value in enumerate(node) for found in leaves(value, (*path, index))]
    return [path]


def changed_at(document: dict, path: tuple) -> dict:
    changed = copy.deepcopy(document)
    parent = changed
    for step in path[:-1]:
        parent = parent[step]
    value = parent[path[-1]]
    if isinstance(value, bool):
        parent[path[-1]] = not value
    elif isinstance(value, int | float):
        parent[path[-1]] = value + 1
    else:
        parent[path[-1]] = value + "x"
    return changed


def foreign_signed(document: dict, *, verification_method: str) -> dict:
    unsigned = {key: value for key, value in document.items() if key != "proof"}
    return proof_add(unsigned, private_key=Ed25519Key.generate(), verification_method=verification_method,
                     created=timezone.now())


# --- the credential -----------------------------------------------------------------------------


def test_a_credential_verifies_and_names_issuer_holder_and_course(credential, certificate):
    check = credential_verify(credential)
    assert check.valid and check.status == "valid" and check.problems == []
    assert (check.issuer, check.holder, check.course) == ("SOE", "Stu DentA", certificate.course_title)
    assert credential["@context"] == [CREDENTIALS_V2, OPEN_BADGES_V3]
    assert credential["type"] == ["VerifiableCredential", "OpenBadgeCredential"]
    assert credential["issuer"]["id"] == "did:web:lms.example.com"
    assert credential["validUntil"] == f"{certificate.valid_until.isoformat()}T23:59:59Z"
    achievement = credential["credentialSubject"]["achievement"]
    assert achievement["achievementType"] == "Certificate"
    assert certificate.passed[0]["assignment"] in achievement["criteria"]["narrative"]
    assert credential["proof"][0]["verificationMethod"] == "did:web:lms.example.com#key-1"


def test_two_downloads_state_the_same_things_and_keep_their_status_entry(certificate):
    first, second = certificate_credential(certificate), certificate_credential(certificate)
    assert {k: v for k, v in first.items() if k != "proof"} == {k: v for k, v in second.items() if k != "proof"}
    assert 0 <= int(first["credentialStatus"]["statusListIndex"]) < STATUS_LIST_SIZE


def test_changing_any_single_leaf_value_fails_it(credential):
    paths = leaves(credential)
    assert len(paths) > 30
    still_valid = [path for path in paths if credential_verify(changed_at(credential, path)).status != "invalid"]
    assert still_valid == []


def test_a_changed_value_is_reported_as_a_broken_signature(credential):
    changed = copy.deepcopy(credential)
    changed["credentialSubject"]["identifier"][0]["identityHash"] = "Someone Else"
    check = credential_verify(changed)
    assert check.status == "invalid"
    assert any("changed after it was signed" in problem for problem in check.problems)


def test_reordering_and_reformatting_change_nothing(credential):
    reordered = json.loads(json.dumps(dict(reversed(list(credential.items())))))
    assert credential_verify(reordered).valid


def test_without_its_proof_it_is_invalid(credential):
    unsigned = {key: value for key, value in credential.items() if key != "proof"}
    check = credential_verify(unsigned)
    assert check.status == "invalid" and any("no proof" in problem for problem in check.problems)


def test_a_credential_signed_by_a_foreign_key_fails(credential):
    claims_ours = foreign_signed(credential, verification_method=credential["proof"][0]["verificationMethod"])
    assert credential_verify(claims_ours).status == "invalid"
    unpublished = foreign_signed(credential, verification_method=f"{issuer_did()}#key-99")
    check = credential_verify(unpublished)
    assert check.status == "invalid"
    assert "It was signed by a key this issuer does not publish." in check.problems
    elsewhere = foreign_signed({**credential, "issuer": {**credential["issuer"], "id": "did:web:evil.example"}},
                               verification_method="did:web:evil.example#key-1")
    check = credential_verify(elsewhere)
    assert check.status == "invalid" and any("issued by did:web:evil.example" in p for p in check.problems)


def test_after_rotation_old_credentials_verify_and_new_ones_use_the_new_key(certificate, capsys):
    before = certificate_credential(certificate)
    call_command("badges_rotate_key")
    assert "key-2" in capsys.readouterr().out
    after = certificate_credential(certificate)
    assert before["proof"][0]["verificationMethod"].endswith("#key-1")
    assert after["proof"][0]["verificationMethod"].endswith("#key-2")
    assert credential_verify(before).valid and credential_verify(after).valid
    assert [(key.kid, key.retired_at is None) for key in SigningKey.objects.all()] == [("key-1", False),
                                                                                        ("key-2", True)]


def test_the_did_document_lists_every_key_ever_used(client, certificate):
    certificate_credential(certificate)
    call_command("badges_rotate_key", stdout=None)
    response = client.get("/.well-known/did.json")
    assert response.status_code == 200 and response["Content-Type"] == "application/did+json"
    document = response.json()
    assert document["id"] == "did:web:lms.example.com"
    ids = [method["id"] for method in document["verificationMethod"]]
    assert ids == ["did:web:lms.example.com#key-1", "did:web:lms.example.com#key-2"]
    assert document["assertionMethod"] == ids
    assert all(method["type"] == "Multikey" and method["publicKeyMultibase"].startswith("z6Mk")
               for method in document["verificationMethod"])


def test_the_issuer_did_encodes_a_port(settings):
    settings.SOE_PUBLIC_URL = "http://127.0.0.1:8000"
    assert issuer_did() == "did:web:127.0.0.1%3A8000"


def test_a_private_key_is_a_file_only_its_owner_reads_and_not_in_the_database(settings, credential):
    key = SigningKey.objects.get()
    path = Path(settings.BADGES_KEY_DIR) / f"{key.kid}.ed25519"
    assert stat.S_IMODE(path.stat().st_mode) == 0o600
    seed = path.read_bytes()
    assert len(seed) == 32 and ed25519_multikey(bytes(Ed25519Key(seed).verify_key)) == key.public_key_multibase
    assert seed.hex() not in json.dumps(did_document())


# --- status, dates ------------------------------------------------------------------------------


def test_a_revoked_certificate_reports_revoked_and_the_published_list_shows_it(client, world, certificate):
    credential = certificate_credential(certificate)
    certificate_revoke(certificate=certificate, by=world.a.instructor, reason="the attempt was someone else's")
    check = credential_verify(credential)
    assert check.status == "revoked" and check.problems == ["Its issuer has revoked it."]
    response = client.get(reverse("badges:status_list", args=[1]))
    assert response.status_code == 200 and response["Content-Type"] == "application/vc+ld+json"
    status_list = response.json()
    assert credential_verify(status_list).valid
    encoded = status_list["credentialSubject"]["encodedList"]
    assert len(gzip.decompress(multibase_base64url_decode(encoded))) * 8 == STATUS_LIST_SIZE
    index = int(credential["credentialStatus"]["statusListIndex"])
    assert encoded_list_bit(encoded, index)
    assert not encoded_list_bit(encoded, (index + 1) % STATUS_LIST_SIZE)


def test_a_valid_certificate_has_its_bit_clear(client, credential):
    encoded = client.get(reverse("badges:status_list", args=[1])).json()["credentialSubject"]["encodedList"]
    assert not encoded_list_bit(encoded, int(credential["credentialStatus"]["statusListIndex"]))


def test_only_status_list_1_exists(client):
    assert client.get(reverse("badges:status_list", args=[2])).status_code == 404


def test_a_credential_past_its_dates_is_expired_and_before_them_not_yet_valid(credential, certificate):
    after = timezone.make_aware(timezone.datetime.combine(certificate.valid_until + timedelta(days=1),
                                                          timezone.datetime.min.time()))
    assert credential_verify(credential, now=after).status == "expired"
    assert credential_verify(credential, now=certificate.issued_at - timedelta(days=1)).status == "not yet valid"


# --- contexts and terms -------------------------------------------------------------------------


def test_expansion_drops_no_term_of_the_credential_and_an_undefined_one_is_reported(credential):
    assert terms_dropped(credential) == []
    with_foo = copy.deepcopy(credential)
    with_foo["credentialSubject"]["foo"] = "unsigned claim"
    assert terms_dropped(with_foo) == ["foo"]
    check = credential_verify(with_foo)
    assert check.status == "invalid" and any("foo" in problem for problem in check.problems)


def test_an_undefined_type_or_a_relative_id_is_reported(credential):
    extra_type = {**credential, "type": [*credential["type"], "Diploma"]}
    assert terms_dropped(extra_type) == ["type Diploma"]
    assert terms_dropped({**credential, "id": "certificate-1"}) == ["id certificate-1"]


def test_the_loader_serves_the_shipped_contexts_and_refuses_any_other_url(monkeypatch, credential):
    assert offline_loader(CREDENTIALS_V2)["document"]["@context"]["@protected"] is True
    with pytest.raises(ContextRefused, match="never fetched"):
        offline_loader("https://www.w3.org/2018/credentials/v1")

    def no_network(*args, **kwargs):
        raise AssertionError("the network was used")

    monkeypatch.setattr(socket.socket, "connect", no_network)
    assert credential_verify(credential).valid
    other = {**credential, "@context": [*credential["@context"], "https://example.com/context.json"]}
    check = credential_verify(other)
    assert check.status == "invalid" and "@context" in check.problems[0]


def schema_errors(value: Any, schema: dict, root: dict, path: str = "$") -> list[str]:
    """The JSON Schema keywords 1EdTech's schema uses (a subset of draft 2019-09), checked."""
    if "$ref" in schema:
        target = root
        for part in schema["$ref"].removeprefix("#/").split("/"):
            target = target[part]
        return schema_errors(value, target, root, path)
    errors = []
    kinds = {"object": dict, "array": list, "string": str, "boolean": bool, "number": int | float}
    if "type" in schema and not isinstance(value, kinds.get(schema["type"], object)):
        return [f"{path}: not {schema['type']}"]
    if "enum" in schema and value not in schema["enum"]:
        errors.append(f"{path}: {value!r} not in enum")
    if "pattern" in schema and isinstance(value, str) and not re.search(schema["pattern"], value):
        errors.append(f"{path}: {value!r} does not match")
    for keyword in ("oneOf", "anyOf"):
        if keyword in schema and all(schema_errors(value, option, root, path) for option in schema[keyword]):
            errors.append(f"{path}: matches none of {keyword}")
    for part in schema.get("allOf", []):
        errors += schema_errors(value, part, root, path)
    if isinstance(value, dict):
        errors += [f"{path}: {name} missing" for name in schema.get("required", []) if name not in value]
        for name, sub in schema.get("properties", {}).items():
            if name in value:
                errors += schema_errors(value[name], sub, root, f"{path}.{name}")
    if isinstance(value, list):
        if len(value) < schema.get("minItems", 0):
            errors.append(f"{path}: too few items")
        if "contains" in schema and all(schema_errors(item, schema["contains"], root) for item in value):
            errors.append(f"{path}: contains none")
        items = schema.get("items")
        for index, item in enumerate(value):
            sub = (items[index] if index < len(items) else schema.get("additionalItems")) \
                if isinstance(items, list) else items
            if sub is not None:
                errors += schema_errors(item, sub, root, f"{path}[{index}]")
    return errors


def test_the_credential_meets_1edtechs_open_badges_schema(credential):
    schema = json.loads(SCHEMA.read_text(encoding="utf-8"))
    assert schema_errors(credential, schema, schema) == []
    without_achievement = copy.deepcopy(credential)
    del without_achievement["credentialSubject"]["achievement"]
    assert schema_errors(without_achievement, schema, schema) == ["$.credentialSubject: achievement missing"]


def test_the_multibase_encodings_match_the_published_test_vector():
    # W3C vc-di-eddsa 1.0, the test key pair: secretKeyMultibase and publicKeyMultibase.
    secret = multibase_base58btc_decode("z3u2en7t5LR2WtQH5PfFqMqwVHBeXouLzo6haApm8XHqvjxq")
    assert secret[:2] == b"\x80\x26"  # the multicodec of an Ed25519 private key
    public = bytes(Ed25519Key(secret[2:]).verify_key)
    assert ed25519_multikey(public) == "z6MkrJVnaZkeFzdQyMZu1cgjg7k1pZZ6pvBQ7XJPt4swbTQ2"
    assert base58btc_decode(base58btc_encode(b"\0\0\x01\xff")) == b"\0\0\x01\xff"


# --- pages --------------------------------------------------------------------------------------


def test_the_download_is_for_those_who_may_see_the_certificate(client, world, certificate):
    url = reverse("badges:credential", args=[certificate.code])
    response = client.get(url)
    assert response.status_code == 302 and response["Location"].startswith(reverse("login"))
    for user, expected in [(world.a.student, 200), (world.a.admin, 200), (world.b.student, 404),
                           (world.b.admin, 404)]:
        client.force_login(user)
        response = client.get(url)
        assert response.status_code == expected, user
        if expected == 200:
            assert response["Content-Disposition"] == \
                f'attachment; filename="certificate-{certificate.code}.credential.json"'
            assert credential_verify(json.loads(response.content)).valid


def test_the_certificate_pages_link_the_open_badge(client, world, certificate):
    client.force_login(world.a.student)
    link = reverse("badges:credential", args=[certificate.code])
    assert link in client.get(reverse("certification:detail", args=[certificate.code])).content.decode()
    assert link in client.get(reverse("certification:list")).content.decode()
    assert reverse("badges:check") in client.get(reverse("certification:verify")).content.decode()


def check_page(client, **data):
    return client.post(reverse("badges:check"), data)


def test_the_check_page_says_valid_for_a_pasted_credential(client, credential):
    assert client.get(reverse("badges:check")).status_code == 200
    response = check_page(client, pasted=json.dumps(credential))
    page = response.content.decode()
    assert response.status_code == 200 and '<h2 id="verdict">Valid</h2>' in page and "Stu DentA" in page


def test_the_check_page_says_invalid_for_a_tampered_file_with_the_reason(client, credential):
    tampered = copy.deepcopy(credential)
    tampered["validUntil"] = "2099-12-31T23:59:59Z"
    upload = SimpleUploadedFile("badge.json", json.dumps(tampered).encode(), content_type="application/json")
    page = check_page(client, file=upload).content.decode()
    assert '<h2 id="verdict">Invalid</h2>' in page and "changed after it was signed" in page


def test_the_check_page_refuses_an_oversized_upload_or_what_is_not_json(client):
    big = SimpleUploadedFile("big.json", b" " * (256 * 1024 + 1), content_type="application/json")
    response = check_page(client, file=big)
    assert response.status_code == 400 and "larger than 256 KB" in response.content.decode()
    response = check_page(client, pasted="not json at all")
    assert response.status_code == 400 and "This is not JSON" in response.content.decode()
    response = check_page(client)
    assert response.status_code == 400 and "Upload a credential file or paste its text." in response.content.decode()


def test_the_check_page_is_rate_limited_with_the_code_lookups(client, monkeypatch):
    monkeypatch.setattr(ratelimit, "LOOKUPS_PER_WINDOW", 1)
    assert check_page(client, pasted="{}").status_code == 200
    response = check_page(client, pasted="{}")
    assert response.status_code == 429 and int(response["Retry-After"]) > 0
