"""Validate every Foxglove message of a recording against Foxglove's published JSON schemas
(the npm package @foxglove/schemas, issue 24): each protobuf message is decoded with the
official protobuf decoder, turned into the JSON form those schemas describe (field names as
in the schema, timestamps as {sec, nsec}, bytes as base64, enums as numbers, every field
present), and validated with `jsonschema`. Prints the count per channel and fails on the
first message that does not validate.

    bash benches/foxglove_schemas.sh DIR      # @foxglove/schemas' JSON schemas into DIR
    pip install mcap mcap-protobuf-support jsonschema
    python3 benches/foxglove_validate.py SESSION.mcap DIR
"""
import base64
import json
import sys
from collections import Counter

import jsonschema
from google.protobuf.descriptor import FieldDescriptor as F
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory


def to_json(msg):
    if msg.DESCRIPTOR.full_name in ("google.protobuf.Timestamp", "google.protobuf.Duration"):
        return {"sec": msg.seconds, "nsec": msg.nanos}
    out = {}
    for f in msg.DESCRIPTOR.fields:
        v = getattr(msg, f.name)
        one = lambda x: (
            to_json(x) if f.type == F.TYPE_MESSAGE
            else base64.b64encode(x).decode() if f.type == F.TYPE_BYTES
            else x
        )
        repeated = f.is_repeated if hasattr(f, "is_repeated") else f.label == F.LABEL_REPEATED
        if repeated:
            out[f.name] = [one(x) for x in v]
        elif f.type == F.TYPE_MESSAGE and not msg.HasField(f.name):
            # an absent sub-message: as the JSON form has it, its default
            out[f.name] = to_json(v)
        else:
            out[f.name] = one(v)
    return out


path, schemas = sys.argv[1], sys.argv[2]
checked = Counter()
with open(path, "rb") as f:
    reader = make_reader(f, decoder_factories=[DecoderFactory()])
    topics = [c.topic for c in reader.get_summary().channels.values() if c.message_encoding == "protobuf"]
    for schema, channel, message, msg in reader.iter_decoded_messages(topics=topics):
        name = schema.name.removeprefix("foxglove.")
        with open(f"{schemas}/{name}.json") as s:
            js = json.load(s)
        doc = to_json(msg)
        try:
            jsonschema.validate(doc, js)
        except jsonschema.ValidationError as e:
            sys.exit(f"{channel.topic} at {message.log_time} ns: not a valid {schema.name}: {e.message} at {list(e.absolute_path)}")
        checked[(channel.topic, schema.name)] += 1
for (topic, name), n in sorted(checked.items()):
    print(f"{topic}: {n} messages valid against @foxglove/schemas' {name}")
if not checked:
    sys.exit("no Foxglove message in the recording")
