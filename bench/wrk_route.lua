-- wrk script for bench/api.py: GET every path of $OCTONAV_PATHS in turn (each thread from its own offset)
-- with the API key $OCTONAV_KEY, and print one JSON line with the latency percentiles at the end.
local paths = {}
for line in io.lines(os.getenv("OCTONAV_PATHS")) do paths[#paths + 1] = line end
wrk.headers["X-API-Key"] = os.getenv("OCTONAV_KEY")

local threads, next_path = {}, 0

function setup(thread)
  thread:set("offset", #threads * 7919)
  table.insert(threads, thread)
end

function init(args)
  next_path = offset
end

function request()
  next_path = next_path + 1
  return wrk.format("GET", paths[(next_path % #paths) + 1])
end

function done(summary, latency, requests)
  local e = summary.errors
  io.write(string.format(
    '{"requests": %d, "duration_s": %.3f, "p50_ms": %.2f, "p95_ms": %.2f, "p99_ms": %.2f, "max_ms": %.2f, '
      .. '"non_2xx": %d, "socket_errors": %d}\n',
    summary.requests, summary.duration / 1e6, latency:percentile(50) / 1e3, latency:percentile(95) / 1e3,
    latency:percentile(99) / 1e3, latency.max / 1e3, e.status, e.connect + e.read + e.write + e.timeout))
end
