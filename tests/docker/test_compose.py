"""docker/compose.yaml against the Compose specification's JSON schema (tests/docker/compose_spec.json, as
docker-compose 1.29.2 ships it: scripts/compose-schema.sh), and what it wires together."""

import json
from pathlib import Path

import jsonschema
import yaml

HERE = Path(__file__).resolve().parent
COMPOSE = HERE.parents[1] / "docker" / "compose.yaml"


def _validator() -> jsonschema.Draft201909Validator:
    return jsonschema.Draft201909Validator(json.loads((HERE / "compose_spec.json").read_text()))


def test_the_compose_file_follows_the_compose_specification():
    doc = yaml.safe_load(COMPOSE.read_text())
    assert [e.message for e in _validator().iter_errors(doc)] == []
    assert set(doc["services"]) == {"postgres", "mlflow", "trainer"}
    assert doc["services"]["mlflow"]["ports"] == ["127.0.0.1:5000:5000"]  # the UI on the loopback interface only
    assert doc["services"]["trainer"]["depends_on"]["mlflow"]["condition"] == "service_healthy"


def test_the_schema_check_catches_a_misspelt_key():
    doc = yaml.safe_load(COMPOSE.read_text())
    doc["services"]["trainer"]["dependson"] = ["mlflow"]
    assert any("dependson" in e.message for e in _validator().iter_errors(doc))
