"""Read a recording with the official MCAP reader and decode every Foxglove channel with the
official protobuf decoder (issue 24): prints each channel's schema, encoding and message count,
and fails on a message that does not decode.

    pip install mcap mcap-protobuf-support
    python3 benches/foxglove_read.py SESSION.mcap
"""
import sys
from collections import Counter

from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

counts = Counter()
with open(sys.argv[1], "rb") as f:
    reader = make_reader(f, decoder_factories=[DecoderFactory()])
    for schema, channel, message in reader.iter_messages():
        counts[(channel.topic, schema.name if schema else "", channel.message_encoding)] += 1
    f.seek(0)
    reader = make_reader(f, decoder_factories=[DecoderFactory()])
    topics = [t for (t, _, e) in counts if e == "protobuf"]
    decoded = Counter()
    for schema, channel, message, msg in reader.iter_decoded_messages(topics=topics):
        decoded[channel.topic] += 1
for (topic, schema, enc), n in sorted(counts.items()):
    extra = f", {decoded[topic]} decoded" if enc == "protobuf" else ""
    print(f"{topic}: {schema} ({enc}) {n} messages{extra}")
bad = [t for t in topics if decoded[t] != counts[next(k for k in counts if k[0] == t)]]
if bad:
    sys.exit(f"not every message decoded: {bad}")
