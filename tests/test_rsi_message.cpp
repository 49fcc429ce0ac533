#include <catch2/catch.hpp>
#include <cstring>
#include <string>

#include "common/rng.h"
#include "kuka_rsi/rsi_message.h"

using namespace cell::rsi;

namespace {
ParseResult parse(const std::string& s, RobFrame& f, const RobSchema& schema = {}) {
  return parseRob(s.data(), s.size(), schema, f);
}
}  // namespace

TEST_CASE("Cartesian and axis data in the usual attribute order") {
  const std::string p =
      "<Rob Type=\"KUKA\"><RIst X=\"612.500000\" Y=\"-40.250000\" Z=\"455.000000\" A=\"179.500000\" B=\"0.250000\" "
      "C=\"-179.750000\"/><RSol X=\"612.500000\" Y=\"-40.250000\" Z=\"455.000000\" A=\"179.500000\" B=\"0.250000\" "
      "C=\"-179.750000\"/><AIPos A1=\"-3.8\" A2=\"-84.1\" A3=\"101.2\" A4=\"0.4\" A5=\"72.9\" A6=\"-2.7\"/><ASPos "
      "A1=\"-3.8\" A2=\"-84.1\" A3=\"101.2\" A4=\"0.4\" A5=\"72.9\" A6=\"-2.7\"/><Delay D=\"0\"/><IPOC>4815162342</IPOC></Rob>";
  RobFrame f;
  REQUIRE(parse(p, f) == ParseResult::Ok);
  CHECK(f.has_rist);
  CHECK(f.has_rsol);
  CHECK(f.has_aipos);
  CHECK(f.has_aspos);
  CHECK(f.rist[0] == 612.5);
  CHECK(f.rist[1] == -40.25);
  CHECK(f.rist[5] == -179.75);
  CHECK(f.aipos[1] == Approx(-84.1));
  CHECK(f.aspos[5] == Approx(-2.7));
  CHECK(f.has_delay);
  CHECK(f.delay == 0);
  CHECK(std::string(f.ipoc.data()) == "4815162342");
  CHECK(f.unknown_elements == 0);
}

TEST_CASE("Sorted attributes / spaces before /> / TYPE instead of Type / Delay") {
  const std::string p =
      "<Rob TYPE=\"KUKA\"><RIst A=\"0.0\" B=\"0.0\" C=\"0.0\" X=\"500.0\" Y=\"0.0\" Z=\"700.0\" /><Delay D=\"2\" "
      "/><IPOC>17</IPOC></Rob>";
  RobFrame f;
  REQUIRE(parse(p, f) == ParseResult::Ok);
  CHECK(f.has_rist);
  CHECK(f.rist[0] == 500.0);
  CHECK(f.rist[2] == 700.0);
  CHECK(f.delay == 2);
  CHECK(std::string(f.ipoc.data()) == "17");
}

TEST_CASE("Axis data only / technology / IO and custom tags / irregular spacing") {
  const std::string p =
      "<Rob Type=\"KUKA\"><AIPos A1=\"10.0\" A2=\"-95.0\" A3=\"95.0\" A4=\"0.0\" A5=\"5.0\" A6=\"0.0\"/><ASPos "
      "A1=\"10.0\" A2=\"-95.0\" A3=\"95.0\" A4=\"0.0\" A5=\"5.0\" A6=\"0.0\"/><Delay D=\"1\"/><Tech C11=\"0.0\" "
      "C12=\"0.0\"  C13=\"0.0\"/><DiL>0</DiL><Digout o1=\"1\" o2=\"0\" o3=\"0\"/><Source1>0.7</Source1><IPOC>800004</IPOC></Rob>";
  RobFrame f;
  REQUIRE(parse(p, f) == ParseResult::Ok);
  CHECK_FALSE(f.has_rist);
  CHECK(f.has_aipos);
  CHECK(f.aipos[0] == 10.0);
  CHECK(f.has_digin);
  CHECK(f.digin == 0);
  CHECK(f.unknown_elements == 3);  // Tech, Digout, Source1
  CHECK(std::string(f.ipoc.data()) == "800004");
}

TEST_CASE("KR C2: nested Dat / status tags / and the IPOC-only first packet") {
  const std::string p =
      "<Rob Type=\"KUKA\"><Dat TaskType=\"b\"><ComStatus>continuous</ComStatus><RIst X=\"93.9\" Y=\"-347.9\" "
      "Z=\"1844.9\" A=\"-126.9\" B=\"24.9\" C=\"-28.2\"/><IPOC>680309708</IPOC><BMode>3</BMode></Dat></Rob>";
  RobFrame f;
  REQUIRE(parse(p, f) == ParseResult::Ok);
  CHECK(f.has_rist);
  CHECK(f.rist[2] == Approx(1844.9));
  CHECK(std::string(f.ipoc.data()) == "680309708");
  REQUIRE(parse("<Rob Type=\"KUKA\"><IPOC>680309696</IPOC></Rob>", f) == ParseResult::Ok);
  CHECK_FALSE(f.has_rist);
  CHECK(std::string(f.ipoc.data()) == "680309696");
}

TEST_CASE("Whitespace and newlines between elements / a trailing newline / 1 to 6 decimals") {
  const std::string p =
      "  <Rob Type=\"KUKA\">\n  <RIst X=\"1.5\" Y=\"2.25\" Z=\"3.125\" A=\"4.0625\" B=\"5.03125\" C=\"6.015625\" />\n"
      "\t<DiL> 5 </DiL>\r\n  <IPOC>\n 42 \n</IPOC>\n</Rob>\n";
  RobFrame f;
  RobSchema schema;
  REQUIRE(parse(p, f, schema) == ParseResult::Ok);
  CHECK(f.rist[0] == 1.5);
  CHECK(f.rist[5] == 6.015625);
  CHECK(f.digin == 5);
  CHECK(std::string(f.ipoc.data()) == "42");
  // A configured digital-input tag.
  RobSchema other;
  REQUIRE(setTag(other.digin_tag, "Digin"));
  REQUIRE(parse("<Rob><Digin>3</Digin><IPOC>1</IPOC></Rob>", f, other) == ParseResult::Ok);
  CHECK(f.digin == 3);
  CHECK_FALSE(setTag(other.digin_tag, "bad tag"));
  CHECK_FALSE(setTag(other.digin_tag, "1abc"));
}

TEST_CASE("Malformed input returns a reason and never crashes") {
  RobFrame f;
  CHECK(parse("", f) == ParseResult::Empty);
  CHECK(parse("   ", f) == ParseResult::Empty);
  CHECK(parse("hello", f) == ParseResult::NotXml);
  CHECK(parse("<Sen Type=\"x\"><IPOC>1</IPOC></Sen>", f) == ParseResult::WrongRoot);
  CHECK(parse("<Rob><IPOC>1</IPOC>", f) == ParseResult::Truncated);
  CHECK(parse("<Rob><RIst X=\"abc\" Y=\"0\" Z=\"0\" A=\"0\" B=\"0\" C=\"0\"/><IPOC>1</IPOC></Rob>", f) == ParseResult::BadNumber);
  CHECK(parse("<Rob><RIst X=\"1\"/></Rob>", f) == ParseResult::NoIpoc);
  CHECK(parse("<Rob><IPOC>12a</IPOC></Rob>", f) == ParseResult::BadIpoc);
  CHECK(parse("<Rob><IPOC>123456789012345678901</IPOC></Rob>", f) == ParseResult::BadIpoc);
  CHECK(parse("<Rob><IPOC>1</IPOC></Rob>garbage", f) == ParseResult::TrailingData);
  CHECK(parse("<Rob><IPOC>1</IPOC></Rob><Rob/>", f) == ParseResult::TrailingData);
  CHECK(parse("<Rob><A><B></A></B><IPOC>1</IPOC></Rob>", f) == ParseResult::Malformed);
  CHECK(parse("<Rob><a><b><c><d><e><f><g><h><i>x</i></h></g></f></e></d></c></b></a><IPOC>1</IPOC></Rob>", f) ==
        ParseResult::TooDeep);
  CHECK(parse(std::string(kMaxPacket + 1, ' '), f) == ParseResult::TooLong);
  CHECK(parseRob(nullptr, 10, RobSchema{}, f) == ParseResult::Empty);
  CHECK(std::string(toString(ParseResult::BadIpoc)) == "bad_ipoc");
  // A partial RIst (a missing attribute) is not taken as a pose.
  REQUIRE(parse("<Rob><RIst X=\"1\" Y=\"2\"/><IPOC>1</IPOC></Rob>", f) == ParseResult::Ok);
  CHECK_FALSE(f.has_rist);
}

TEST_CASE("Every truncation of a valid packet is rejected without crashing - random bytes too") {
  const std::string p =
      "<Rob Type=\"KUKA\"><RIst X=\"612.5\" Y=\"-40.25\" Z=\"455.0\" A=\"179.5\" B=\"0.25\" C=\"-179.75\"/>"
      "<Delay D=\"0\"/><IPOC>4815162342</IPOC></Rob>";
  RobFrame f;
  for (std::size_t n = 0; n < p.size(); ++n) CHECK(parseRob(p.data(), n, RobSchema{}, f) != ParseResult::Ok);
  CHECK(parseRob(p.data(), p.size(), RobSchema{}, f) == ParseResult::Ok);
  cell::Rng rng(9);
  int ok = 0;
  for (int i = 0; i < 20000; ++i) {
    std::string s = p;
    const int flips = static_cast<int>(rng.integer(1, 4));
    for (int k = 0; k < flips; ++k) s[static_cast<std::size_t>(rng.integer(0, static_cast<int64_t>(s.size()) - 1))] = static_cast<char>(rng.integer(0, 255));
    ok += parseRob(s.data(), s.size(), RobSchema{}, f) == ParseResult::Ok ? 1 : 0;
  }
  CHECK(ok < 20000);  // most mutations are caught; none crash (ASan runs this too)
}

TEST_CASE("Sen: fixed 6 decimals / configured tags / IPOC verbatim") {
  SenSchema s;
  SenFrame sen;
  sen.correction = {0.125, 0.0, -0.5, 0.0000004, -0.0000006, 1234.5};
  sen.digout = true;
  char buf[512];
  const std::size_t n = writeSen(s, sen, "4815162342", 10, buf, sizeof buf);
  CHECK(std::string(buf, n) ==
        "<Sen Type=\"ImFree\"><RKorr X=\"0.125000\" Y=\"0.000000\" Z=\"-0.500000\" A=\"0.000000\" B=\"-0.000001\" "
        "C=\"1234.500000\"/><DiO>1</DiO><Stop>0</Stop><IPOC>4815162342</IPOC></Sen>");
  SenSchema axis;
  axis.axis = true;
  REQUIRE(setTag(axis.correction_tag, "AK"));
  axis.send_stop = true;
  axis.digout_tag[0] = 0;
  sen = {};
  sen.correction[0] = 0.5;
  sen.stop = true;
  const std::size_t m = writeSen(axis, sen, "17", 2, buf, sizeof buf);
  CHECK(std::string(buf, m) ==
        "<Sen Type=\"ImFree\"><AK A1=\"0.500000\" A2=\"0.000000\" A3=\"0.000000\" A4=\"0.000000\" A5=\"0.000000\" "
        "A6=\"0.000000\"/><Stop>1</Stop><IPOC>17</IPOC></Sen>");
  CHECK(writeSen(s, sen, "17", 2, buf, 40) == 0);  // does not fit: nothing half-written is used
  // Non-finite values are never sent.
  sen.correction[0] = std::numeric_limits<double>::quiet_NaN();
  const std::size_t k = writeSen(s, sen, "1", 1, buf, sizeof buf);
  CHECK(std::string(buf, k).find("X=\"0.000000\"") != std::string::npos);
}
