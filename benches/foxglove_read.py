"""Read a recording with the official MCAP reader and decode every Foxglove channel with the
official protobuf decoder (issue 24), and validate every JSON message against its channel's
JSON schema (`jsonschema`, when installed): prints each channel's schema, encoding and message
count, and fails on a message that does not decode or validate.

    pip install mcap mcap-protobuf-support jsonschema
    python3 benches/foxglove_read.py SESSION.mcap
"""
import json
import sys
from collections import Counter

from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

try:
    import jsonschema
except ImportError:
    jsonschema = None

counts = Counter()
valid = Counter()
invalid = []
with open(sys.argv[1], "rb") as f:
    reader = make_reader(f, decoder_factories=[DecoderFactory()])
    for schema, channel, message in reader.iter_messages():
        counts[(channel.topic, schema.name if schema else "", channel.message_encoding)] += 1
        if jsonschema and channel.message_encoding == "json" and schema:
            try:
                jsonschema.validate(json.loads(message.data), json.loads(schema.data))
                valid[channel.topic] += 1
            except (ValueError, jsonschema.ValidationError) as e:
                invalid.append((channel.topic, str(e).splitlines()[0]))
    f.seek(0)
    reader = make_reader(f, decoder_factories=[DecoderFactory()])
    topics = [t for (t, _, e) in counts if e == "protobuf"]
    decoded = Counter()
    for schema, channel, message, msg in reader.iter_decoded_messages(topics=topics):
        decoded[channel.topic] += 1
for (topic, schema, enc), n in sorted(counts.items()):
    extra = f", {decoded[topic]} decoded" if enc == "protobuf" else ""
    if enc == "json" and jsonschema:
        extra = f", {valid[topic]} valid against its JSON schema"
    print(f"{topic}: {schema} ({enc}) {n} messages{extra}")
bad = [t for t in topics if decoded[t] != counts[next(k for k in counts if k[0] == t)]]
if bad:
    sys.exit(f"not every message decoded: {bad}")
if invalid:
    sys.exit(f"{len(invalid)} JSON messages not valid against their schema, the first: {invalid[0]}")
