# Configuration of openapi-python-client for this spec (see docs/python.md):
#   openapi-python-client generate --path api/openapi.yaml --config api/openapi-python-client.yaml
project_name_override: pegq-client
package_name_override: pegq_client
# The pictures are SVG text: the generator knows no image/* type, so it reads them as text
# (the routes return str) instead of dropping their responses.
content_type_overrides:
  image/svg+xml: text/plain
